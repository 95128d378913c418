"""The Stackelberg human: best-responds to the robot's current plan, and never learns."""

from __future__ import annotations

import numpy as np

from server.humans.base import Memory, Moment, SimulatedHuman


class StackelbergHuman(SimulatedHuman):
    """Eq. (1)'s follower: it sees the plan the robot made this step and best-responds.

    Where no plan is handed over (the online study's choice), it works out the
    plan a Stackelberg robot would make from the state it sees (``plan_seen``).
    """

    name = "stackelberg"

    def expected_robot(self, now: Moment, memory: Memory, rng: np.random.Generator) -> np.ndarray:
        return self.plan_seen(now.state, now.robot_plan, rng)
