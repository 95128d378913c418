"""The Stackelberg human: best-responds to the robot's current plan, and never learns."""

from __future__ import annotations

import numpy as np

from server.humans.base import Memory, Response, SimulatedHuman
from server.planners.stackelberg import Prediction, StackelbergPlanner
from server.sim.agents import ROBOT


class StackelbergHuman(SimulatedHuman):
    """Eq. (1)'s follower: it sees the plan the robot made this step and best-responds.

    Where no plan is handed over (the online study's choice), it works out the
    plan a Stackelberg robot would make from the state it sees.
    """

    name = "stackelberg"

    def respond(
        self,
        state: np.ndarray,
        memory: Memory,
        robot_plan: Prediction | None,
        rng: np.random.Generator,
        t: int,
    ) -> Response:
        if robot_plan is None:
            planner = StackelbergPlanner(self.scenario, self.config)
            robot_plan = planner.plan(state, planner.initial_memory(), rng).prediction
        robot = np.asarray(robot_plan.robot_states, dtype=float)
        if robot.shape[0] != self.horizon + 1 or not np.allclose(robot[0], state[ROBOT]):
            raise ValueError("the robot's plan must start at the current state, over the horizon")
        return self.best_response(state, robot)
