"""The Belief human: infers whether the robot coordinates (eq. 4) and best-responds to that.

Its hypotheses are the Belief Entropy robot's: a *cooperative* robot gives
way before contact (its coordination reward charges every step the bodies
come within ``coop_radius``), an *aggressive* one does not (only within
``aggressive_radius``). After each interaction it updates
``b(theta) ~ b(theta) exp(beta R_R^theta(xi))`` from what it saw (eq. 4).

Each planning step it best-responds to the robot's plan, expecting that
plan to be carried through into contact only if the robot is aggressive: a
manoeuvre's collision cost counts with probability b(aggressive). This is
exactly the human the Belief Entropy planner models, so that planner's
eq. (5) reasons about the human it meets.
"""

from __future__ import annotations

import numpy as np

from server.humans.base import Memory, Response, SimulatedHuman
from server.planners.belief_entropy import (
    BeliefEntropyPlanner,
    expected_human_return,
    normalise_log,
)
from server.planners.stackelberg import Prediction
from server.sim.rollout import score_pairs
from server.sim.scenarios.base import Scenario


class BeliefHuman(SimulatedHuman):
    name = "belief"

    def __init__(self, scenario: Scenario, config=None) -> None:  # type: ignore[no-untyped-def]
        super().__init__(scenario, config)
        # R_R^theta of an observed interaction is the Belief Entropy planner's.
        self.hypotheses = BeliefEntropyPlanner(scenario, self.config)

    def initial_memory(self) -> Memory:
        prior = np.log(np.asarray(self.config.belief_prior, dtype=float))
        return {**super().initial_memory(), "log_belief": normalise_log(prior).tolist()}

    def belief(self, memory: Memory) -> np.ndarray:
        """(cooperative, aggressive) probabilities."""
        return np.exp(np.asarray(memory["log_belief"], dtype=float))

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        """Eq. (4): the belief times exp(beta R_R^theta) of the interaction just seen."""
        mem = super().end_interaction(memory, states)
        returns = self.hypotheses.interaction_return(states)
        log_b = np.asarray(memory["log_belief"], dtype=float) + self.config.belief_beta * returns
        mem["log_belief"] = normalise_log(log_b).tolist()
        return mem

    def objective(self, human_return: np.ndarray, collisions: np.ndarray, memory: Memory):  # type: ignore[no-untyped-def]
        """Expected return: the collision cost is paid only if the robot is aggressive."""
        p = self.belief(memory)[1]
        return expected_human_return(human_return, collisions, p, shaped=self.costs is not None)

    def respond(
        self,
        state: np.ndarray,
        memory: Memory,
        robot_plan: Prediction | None,
        rng: np.random.Generator,
        t: int,
    ) -> Response:
        robot = self.plan_seen(state, robot_plan, rng)
        _, human = self.candidates(state)
        pairs = score_pairs(
            self.model, robot[None], human.states, self.config.collision_margin, self.costs
        )
        value = self.objective(pairs.human_return, pairs.collision.sum(axis=-1), memory)[0]
        m = int(value.argmax())
        return Response(human.controls[m], human.states[m], robot, human.labels[m])
