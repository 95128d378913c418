"""Belief Entropy (eqs. 4-5): keep the human unsure how the robot coordinates.

The human's belief b over two hypotheses about the robot's coordination
reward is updated by eq. (4) after every interaction (``server.planners.belief``:
by default as a choice probability normalised over the robot's
alternatives). While planning, the robot predicts the belief after this
interaction from the evidence seen so far plus what each candidate would add
now, and adds ``lambda * H(b_next)`` to its objective (eq. 5).

Its model of the human best-responds to the expected robot reaction under b:
a cooperative robot gives way before contact, an aggressive one does not, so
the human expects to pay for contact only with the probability that the
robot is aggressive (``expected_human_return``).
"""

from __future__ import annotations

import numpy as np

from server.planners import belief
from server.planners.stackelberg import Memory, Pairs, StackelbergPlanner
from server.sim.rewards import COLLISION_HUMAN

HYPOTHESES = belief.HYPOTHESES
entropy = belief.entropy
normalise_log = belief.normalise_log


def expected_human_return(
    human_return: np.ndarray, collisions: np.ndarray, p_aggressive: float, shaped: bool
) -> np.ndarray:
    """The human's return when contact costs it only if the robot is aggressive.

    A cooperative robot gives way before contact, so the human expects the
    paper's -100 a step of contact with probability ``p_aggressive``. The
    paper's U2 already charges contact in full (the part a cooperative robot
    spares is given back); shaped costs do not charge it at all (it is added).
    """
    if shaped:
        return human_return - COLLISION_HUMAN * p_aggressive * collisions
    return human_return + COLLISION_HUMAN * (1.0 - p_aggressive) * collisions


class BeliefEntropyPlanner(StackelbergPlanner):
    name = "belief-entropy"

    def initial_memory(self) -> Memory:
        return {
            **super().initial_memory(),
            "log_belief": belief.prior(self.config),
            **self._fresh_evidence(),
        }

    @staticmethod
    def _fresh_evidence() -> Memory:
        return {"seen": [], "evidence": [0.0, 0.0]}

    def belief(self, memory: Memory) -> np.ndarray:
        """The human's current belief (cooperative, aggressive)."""
        return belief.probabilities(memory)

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        mem = super().end_interaction(memory, states)
        mem["log_belief"] = belief.updated(self, memory, states)
        mem.update(self._fresh_evidence())
        return mem

    def observe(self, state: np.ndarray, memory: Memory) -> None:
        """Keep the states at the planning step, and judge each window as it completes."""
        if int(memory.get("step", 0)) % self.stride:
            return
        seen = [*memory.get("seen", []), np.asarray(state).round(6).tolist()]
        memory["seen"] = seen
        h = self.config.horizon
        if self.config.belief_update == "normalised" and len(seen) > h and (len(seen) - 1) % h == 0:
            window = np.asarray(seen[-h - 1 :], dtype=float)
            gained = belief.interaction_loglik(
                self.model, self.costs, self.config, self.tables.robot, window
            )
            memory["evidence"] = (np.asarray(memory["evidence"]) + gained).tolist()

    def evidence_so_far(self, memory: Memory) -> np.ndarray:
        """log-likelihood (2,) of what the human has seen this interaction."""
        if self.config.belief_update == "literal":
            seen = np.asarray(memory.get("seen") or np.zeros((0, 2, 4)), dtype=float)
            # At the planning step; the update sums the control steps (stride as many).
            return self.stride * belief.literal_loglik(self.model, self.costs, self.config, seen)
        return np.asarray(memory.get("evidence", [0.0, 0.0]), dtype=float)

    def human_objective(self, pairs: Pairs, memories: list[Memory]) -> np.ndarray:
        p_aggressive = np.array([self.belief(m)[1] for m in memories])[:, None, None]
        return expected_human_return(
            pairs.rollout.human_return, pairs.rollout.collision.sum(axis=-1), p_aggressive,
            shaped=self.costs is not None,
        )  # fmt: skip

    def pair_returns(self, pairs: Pairs) -> np.ndarray:
        """R_theta (B, K, M, 2) of each pair over the look-ahead."""
        ro = pairs.rollout
        robot = ro.robot_states[..., :, None, 1:, :]
        human = ro.human_states[..., None, :, 1:, :]
        task, near = ro.robot_task, None
        if task is None:
            task = belief.robot_task(self.model, self.costs, robot, human)
        elif self.config.belief_coordination == "robot":
            near = ro.robot_reward - task  # the shaped near term: the robot's coordination
        coord = belief.coordination(self.config, ro.separation, near)
        return task.sum(axis=-1)[..., None] + coord

    def prepare(self, manoeuvres: Pairs, memories: list[Memory]) -> dict[str, np.ndarray]:
        """The belief so far (B, 2) and, normalised, the log of the choice's denominator over
        the robot's manoeuvres under each human response (B, M, 2)."""
        log_b = np.stack(
            [np.asarray(m["log_belief"], dtype=float) + self.evidence_so_far(m) for m in memories]
        )
        if self.config.belief_update == "literal":
            return {"log_b": log_b}
        alt = belief.rationality(self.config, self.costs) * self.pair_returns(
            manoeuvres
        )  # (B, K', M, 2)
        top = alt.max(axis=1)
        return {"log_b": log_b, "z": top + np.log(np.exp(alt - top[:, None]).sum(axis=1))}

    def next_belief(self, pairs: Pairs, context: dict[str, np.ndarray]) -> np.ndarray:
        """(B, K, M, 2) log-belief after this interaction if each pair's prediction came true."""
        log_b = context["log_b"][:, None, None, :]
        own = belief.rationality(self.config, self.costs) * self.pair_returns(pairs)  # (B, K, M, 2)
        if self.config.belief_update == "literal":
            return belief.normalise_log(log_b + own * self.stride)
        # The choice now: each pair against the robot's manoeuvres from this state, under the
        # same human response (the pair itself among the alternatives).
        return belief.normalise_log(log_b + own - np.logaddexp(context["z"][:, None], own))

    def robot_bonus(
        self, pairs: Pairs, memories: list[Memory], context: dict[str, np.ndarray]
    ) -> np.ndarray | float:
        if self.config.belief_lambda == 0:
            return 0.0
        return self.config.belief_lambda * entropy(self.next_belief(pairs, context))
