"""Belief Entropy (eqs. 4-5): keep the human unsure how the robot coordinates.

Two hypotheses theta about the robot's coordination reward ``r_coord``:
*cooperative* (-10 a step whenever the bodies come within ``coop_radius``)
and *aggressive* (only within ``aggressive_radius``); ``r_R^theta = -v_H +
r_coord^theta``. "Within r" means the bodies, each grown by r/2 on every
side, overlap. After each interaction xi the human's belief is updated by
eq. (4), ``b <- b * exp(beta * R_R^theta(xi))`` normalised (kept as logs).

While planning, the robot predicts the belief after the current interaction
from what it has seen so far plus each candidate's predicted continuation and
adds ``lambda * H(b_next)`` (eq. 5). Its human model best-responds to the
expected robot reaction under b: a cooperative robot would give way before
contact, an aggressive one would not, so the human expects to pay the
collision cost only with the probability that the robot is aggressive.
"""

from __future__ import annotations

import numpy as np

from server.planners.stackelberg import Memory, Pairs, StackelbergPlanner
from server.sim.agents import HUMAN, ROBOT
from server.sim.rewards import COLLISION_HUMAN, COLLISION_ROBOT
from server.sim.world import separation

HYPOTHESES = ("cooperative", "aggressive")


def normalise_log(log_b: np.ndarray) -> np.ndarray:
    """Log-probabilities normalised along the last axis (log-sum-exp)."""
    top = log_b.max(axis=-1, keepdims=True)
    return log_b - (top + np.log(np.exp(log_b - top).sum(axis=-1, keepdims=True)))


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


def entropy(log_b: np.ndarray) -> np.ndarray:
    """Shannon entropy (nats) of normalised log-probabilities along the last axis."""
    p = np.exp(log_b)
    return -(p * np.where(p > 0, log_b, 0.0)).sum(axis=-1)


class BeliefEntropyPlanner(StackelbergPlanner):
    name = "belief-entropy"

    @property
    def radii(self) -> tuple[float, float]:
        return (self.config.coop_radius, self.config.aggressive_radius)

    def initial_memory(self) -> Memory:
        prior = np.log(np.asarray(self.config.belief_prior, dtype=float))
        return {
            **super().initial_memory(),
            "log_belief": normalise_log(prior).tolist(),
            "coord_so_far": [0.0, 0.0],
        }

    def belief(self, memory: Memory) -> np.ndarray:
        """The human's current belief (cooperative, aggressive)."""
        return np.exp(np.asarray(memory["log_belief"], dtype=float))

    def coordination_from_separation(self, sep: np.ndarray) -> np.ndarray:
        """Per-step r_coord under each hypothesis, ``(..., 2)``, from body separations ``(...)``."""
        radii = np.asarray(self.radii)
        return -COLLISION_ROBOT * (sep[..., None] < radii / 2).astype(float)

    def coordination(self, robot: np.ndarray, human: np.ndarray) -> np.ndarray:
        """Per-step r_coord under each hypothesis, ``(..., 2)``, for states ``(..., 4)``."""
        return self.coordination_from_separation(separation(self.scenario, robot, human))

    def interaction_return(self, states: np.ndarray) -> np.ndarray:
        """R_R^theta(xi) for an observed interaction ``(T + 1, 2, 4)``: shape (2,)."""
        states = np.asarray(states, dtype=float)
        robot, human = states[:, ROBOT], states[:, HUMAN]
        task = -human[:, 3] if self.scenario.human.kind == "car" else -np.hypot(*human[:, 2:].T)
        return task.sum() + self.coordination(robot, human).sum(axis=0)

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        mem = super().end_interaction(memory, states)
        log_b = np.asarray(memory["log_belief"], dtype=float)
        log_b = normalise_log(log_b + self.config.belief_beta * self.interaction_return(states))
        mem["log_belief"] = log_b.tolist()
        mem["coord_so_far"] = [0.0, 0.0]
        return mem

    def observe(self, state: np.ndarray, memory: Memory) -> None:
        seen = np.asarray(memory["coord_so_far"], dtype=float)
        memory["coord_so_far"] = (seen + self.coordination(state[ROBOT], state[HUMAN])).tolist()

    def human_objective(self, pairs: Pairs, memory: Memory) -> np.ndarray:
        return expected_human_return(
            pairs.rollout.human_return, pairs.rollout.collision.sum(axis=-1),
            self.belief(memory)[1], shaped=self.costs is not None,
        )  # fmt: skip

    def next_belief(self, pairs: Pairs, memory: Memory) -> np.ndarray:
        """(K, M, 2) log-belief after the interaction if each pair's prediction came true."""
        predicted = self.coordination_from_separation(pairs.rollout.separation)
        predicted = predicted.sum(axis=2) * self.stride
        seen = np.asarray(memory["coord_so_far"], dtype=float)
        log_b = np.asarray(memory["log_belief"], dtype=float)
        # The task reward -v_H is common to both hypotheses and cancels in the normalisation.
        return normalise_log(log_b + self.config.belief_beta * (seen + predicted))

    def robot_bonus(self, pairs: Pairs, memory: Memory) -> np.ndarray | float:
        if self.config.belief_lambda == 0:
            return 0.0
        return self.config.belief_lambda * entropy(self.next_belief(pairs, memory))
