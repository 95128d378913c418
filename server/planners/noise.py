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
        self, actions: np.ndarray, human_states: np.ndarray, states: np.ndarray
    ) -> np.ndarray:
        """Whether robot actions ``(B, S, H, 2)`` keep every predicted step's reward >= delta,
        ``(B, S)``, against each world's predicted human ``(B, H + 1, 4)`` from its joint
        state ``(B, 2, 4)``."""
        xs = dynamics.rollout(states[:, None, ROBOT], actions, self.model.dt, self.model.robot)
        ev = evaluate(
            self.model, xs[..., 1:, :], human_states[:, None, 1:], self.config.collision_margin
        )
        return (ev.robot_reward >= self.config.noise_delta).all(axis=-1)

    def perturb_batch(
        self, actions: np.ndarray, predictions: list[Prediction], states: np.ndarray,
        memories: list[Memory], rngs: list[np.random.Generator],
    ) -> np.ndarray:  # fmt: skip
        """Every world's draws at one scale are checked in one call; a world whose draws
        fall short draws again from its own generator at the next, so each world's
        result is what it gets alone."""
        cfg = self.config
        std = np.asarray(cfg.noise_std, dtype=float)
        if not std.any():
            return actions
        out = np.array(actions, dtype=float)
        human = np.stack([p.human_states for p in predictions])
        pending = np.arange(len(out))
        scale = 1.0
        for _ in range(cfg.noise_max_shrinks + 1):
            eps = np.stack(
                [rngs[w].normal(size=(cfg.noise_samples + 1, *out.shape[1:])) for w in pending]
            )
            noisy = clip(out[pending, None] + eps * (std * scale), self._lo, self._hi)
            ok = self.constraint_holds(noisy, human[pending], states[pending])
            met = ok[:, 1:].mean(axis=1) >= cfg.noise_probability
            out[pending[met]] = noisy[met, 0]
            pending = pending[~met]
            if not len(pending):
                break
            scale *= cfg.noise_shrink
        return out  # worlds still pending keep the plain plan
