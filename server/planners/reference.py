"""Reference nested optimiser for eq. (1), for benchmarks and tests only.

It solves the Stackelberg game the way the paper's public study code does:
scipy's SLSQP over the robot's action sequence, where every evaluation of the
robot's objective runs another SLSQP for the human's best response, with
finite-difference gradients, a cold start at zero controls, a horizon of a
few decision steps and a few iterations. Gradient-based solvers need a
smooth cost, so contact enters as a logistic function of the body separation
(``smooth_width`` metres wide, centred on the planner's safety margin); the
model, horizon, penalties and the human's reaction time are otherwise
:class:`StackelbergPlanner`'s, so the two can be compared on time and, by one
common evaluator, on the plans they find.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from server.planners.config import PlannerConfig
from server.planners.stackelberg import StackelbergPlanner, _control_bounds
from server.sim import dynamics
from server.sim.agents import HUMAN, ROBOT
from server.sim.rewards import COLLISION_HUMAN, COLLISION_ROBOT, OFF_ROAD_HUMAN
from server.sim.rollout import score_pairs
from server.sim.world import on_road


class ReferencePlanner:
    """Nested SLSQP on ``decisions`` piecewise-constant controls spanning the planner's horizon."""

    def __init__(
        self,
        planner: StackelbergPlanner,
        decisions: int = 4,
        outer_iterations: int = 5,
        inner_iterations: int = 10,
        smooth_width: float = 0.5,
    ) -> None:
        self.smooth_width = smooth_width
        self.planner = planner
        self.cfg: PlannerConfig = planner.config
        self.model = planner.model
        self.decisions = decisions
        self.outer_iterations = outer_iterations
        self.inner_iterations = inner_iterations
        h = self.cfg.horizon
        # Which decision step each planning step belongs to.
        self._hold = np.minimum(np.arange(h) * decisions // h, decisions - 1)
        lo_r, hi_r = _control_bounds(self.model.robot)
        lo_h, hi_h = _control_bounds(self.model.human)
        self._bounds_r = [
            (lo, hi) for _ in range(decisions) for lo, hi in zip(lo_r, hi_r, strict=True)
        ]
        self._bounds_h = [
            (lo, hi) for _ in range(decisions) for lo, hi in zip(lo_h, hi_h, strict=True)
        ]

    def expand(self, z: np.ndarray) -> np.ndarray:
        """Decision vector ``(2 * decisions,)`` -> action sequence ``(H, 2)``."""
        return np.asarray(z, dtype=float).reshape(self.decisions, 2)[self._hold]

    def _returns(self, state: np.ndarray, u_r: np.ndarray, u_h: np.ndarray) -> tuple[float, float]:
        xr = dynamics.rollout(state[ROBOT], u_r[None], self.model.dt, self.model.robot)
        xh = dynamics.rollout(state[HUMAN], u_h[None], self.model.dt, self.model.human)
        pr = score_pairs(self.model, xr, xh, inflate=self.cfg.collision_margin)
        z = (pr.separation[0, 0] - self.cfg.collision_margin) / self.smooth_width
        contact = 0.5 * (1.0 - np.tanh(0.5 * z))  # logistic(-z), overflow-free
        v_h = xh[0, 1:, 3] if self.model.human.kind == "car" else xh[0, 1:, 2]
        if self.model.reward == "drone":
            v_r = xr[0, 1:, 3]  # the drone flies along +y
            j_r = float((v_r - COLLISION_ROBOT * contact).sum())
            j_h = float((v_h - COLLISION_HUMAN * contact).sum())
        else:
            off_h = (~pr.human_on_road[0]).astype(float)
            j_r = float((-v_h - COLLISION_ROBOT * contact).sum())
            j_h = float((v_h - OFF_ROAD_HUMAN * off_h - COLLISION_HUMAN * contact).sum())
        off_r = float((~on_road(self.model, xr[0, 1:])).sum())
        return j_r - self.cfg.robot_off_road_penalty * off_r, j_h

    def human_actions(self, z: np.ndarray) -> np.ndarray:
        """The human's actions ``(H, 2)``: it keeps its course for the planner's reaction time
        (``human_delay`` planning steps), then follows its decision vector."""
        u = self.expand(z).copy()
        u[: self.planner.human_delay] = 0.0
        return u

    def best_response(self, state: np.ndarray, u_r: np.ndarray) -> np.ndarray:
        """The human's SLSQP best response ``(H, 2)`` to robot actions ``(H, 2)``."""
        res = minimize(
            lambda z: -self._returns(state, u_r, self.human_actions(z))[1],
            np.zeros(2 * self.decisions),
            method="SLSQP",
            bounds=self._bounds_h,
            options={"maxiter": self.inner_iterations},
        )
        return self.human_actions(res.x)

    def plan(self, state: np.ndarray) -> np.ndarray:
        """Robot actions ``(H, 2)`` at the planner's step."""
        state = np.asarray(state, dtype=float)

        def robot_cost(z: np.ndarray) -> float:
            u_r = self.expand(z)
            return -self._returns(state, u_r, self.best_response(state, u_r))[0]

        res = minimize(
            robot_cost,
            np.zeros(2 * self.decisions),
            method="SLSQP",
            bounds=self._bounds_r,
            options={"maxiter": self.outer_iterations},
        )
        return self.expand(res.x)
