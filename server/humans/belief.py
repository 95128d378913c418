"""The Belief human: infers whether the robot coordinates (eq. 4) and responds to that.

Its hypotheses are the Belief Entropy robot's (``server.planners.belief``): a
*cooperative* robot avoids contact with the planner's margin, and so gives way
to a human who insists; an *aggressive* one avoids only actual contact.
After each interaction it updates its belief by eq. (4), by default as a
choice probability over what the robot could have done.

Each planning step it picks among its manoeuvres against the robot's plan,
expecting that plan to be carried through into contact only if the robot is
aggressive: a manoeuvre's contact cost counts with probability b(aggressive).
This is exactly the human the Belief Entropy planner models, so that
planner's eq. (5) reasons about the human it meets.
"""

from __future__ import annotations

import numpy as np

from server.humans.base import Memory, Moment, SimulatedHuman
from server.planners import belief
from server.planners.belief_entropy import expected_human_return
from server.sim.rollout import PairRollout


class BeliefHuman(SimulatedHuman):
    name = "belief"

    def initial_memory(self) -> Memory:
        return {**super().initial_memory(), "log_belief": belief.prior(self.config)}

    def belief(self, memory: Memory) -> np.ndarray:
        """(cooperative, aggressive) probabilities."""
        return belief.probabilities(memory)

    def end_interaction(
        self, memory: Memory, states: np.ndarray, points: float | None = None
    ) -> Memory:
        """Eq. (4): the belief times the likelihood of what the robot did."""
        mem = super().end_interaction(memory, states, points)
        mem["log_belief"] = belief.updated(self, memory, states)
        return mem

    def expected_robot(self, now: Moment, memory: Memory, rng: np.random.Generator) -> np.ndarray:
        return self.plan_seen(now.state, now.robot_plan, rng)

    def value(self, pairs: PairRollout, memory: Memory) -> np.ndarray:
        """Expected return: contact costs only if the robot is aggressive."""
        p = self.belief(memory)[1]
        return expected_human_return(
            pairs.human_return[0], pairs.collision[0].sum(axis=-1), p, self.costs is not None
        )
