"""Noise (eq. 2): Gaussian noise on the Stackelberg actions under a chance constraint.

``u_R = u_R* + eps`` with ``eps ~ N(0, Sigma)``, ``Sigma = diag(noise_std**2)``.
The noise must keep the predicted per-step robot reward
``r_R(s^t, u_R^t, u_H*^t)`` at or above ``delta`` at every planning step with
probability ``noise_probability``. At each scale the planner estimates that
probability from ``noise_samples`` fresh draws; if it falls short, Sigma
shrinks (by ``noise_shrink**2``), at most ``noise_max_shrinks`` times, after
which the plain Stackelberg plan is used. The executed draw is independent
of the draws that estimated the probability, so the rate at which executed
plans satisfy the constraint is the estimated one.
"""

from __future__ import annotations

import numpy as np

from server.planners.stackelberg import Memory, Prediction, StackelbergPlanner
from server.sim import dynamics
from server.sim.agents import ROBOT
from server.sim.fastmath import clip
from server.sim.world import evaluate


class NoisePlanner(StackelbergPlanner):
    name = "noise"

    def constraint_holds(
        self, actions: np.ndarray, prediction: Prediction, state: np.ndarray
    ) -> np.ndarray:
        """Whether robot actions ``(..., H, 2)`` keep every predicted step's reward >= delta."""
        xs = dynamics.rollout(state[ROBOT], actions, self.model.dt, self.model.robot)
        ev = evaluate(
            self.model, xs[..., 1:, :], prediction.human_states[1:], self.config.collision_margin
        )
        return (ev.robot_reward >= self.config.noise_delta).all(axis=-1)

    def perturb(
        self, actions: np.ndarray, prediction: Prediction, state: np.ndarray,
        memory: Memory, rng: np.random.Generator,
    ) -> np.ndarray:  # fmt: skip
        cfg = self.config
        std = np.asarray(cfg.noise_std, dtype=float)
        if not std.any():
            return actions
        scale = 1.0
        for _ in range(cfg.noise_max_shrinks + 1):
            eps = rng.normal(size=(cfg.noise_samples + 1, *actions.shape)) * (std * scale)
            noisy = clip(actions[None] + eps, self._lo, self._hi)
            ok = self.constraint_holds(noisy, prediction, state)
            if ok[1:].mean() >= cfg.noise_probability:
                return noisy[0]
            scale *= cfg.noise_shrink
        return actions
