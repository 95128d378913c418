"""Shaped planning costs: the terms the paper's authors optimised in their study code.

The paper states the rewards of eqs. (U1)-(U2); the MPCs of the authors'
study code (Ian-White-hz/Multi-GEM, ``stackelberg/icra_influence/carlo``)
optimised shaped costs instead: each agent pays for coming within a radius
of the other (centre distance), is rewarded for its speed along the road,
and, per setting, pays to match the other's lateral position, to hold a
heading, or to approach a target point. A scenario carries these as a named
reward set (``Scenario.reward_sets["authors"]``) that a planner may plan
with (``PlannerConfig.rewards``); scores and outcomes always use the paper's
exact rewards.

Costs are per second (the authors stepped at 1 s). Like the paper's rewards
they enter a planner's objective as per-second rates summed over its
planning steps, so both sets, and the planner's own penalties, share one
scale. The near term is the agent's coordination (what a robot that
coordinates pays for coming close); the rest is its task. Velocity terms take the
velocity times ``speed_scale``: the authors' cars drove at 0.5-1.75 m/s, and
scaling our speeds into their range keeps the balance between speed and
distance that their weights were chosen for.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from server.sim import dynamics, kernels
from server.sim.agents import AgentSpec
from server.sim.fastmath import norm2

Point = tuple[float, float]


@dataclass(frozen=True)
class AgentCosts:
    """One agent's shaped cost per second; a zero weight switches a term off.

    near : ``near_weight * max(0, near_radius - d) ** near_power``, ``d`` the
        distance between the two centres.
    speed : minus ``speed_weight * (v . speed_axis * speed_scale) ** speed_power``
        (for power 2 the square, whatever the sign, as the authors wrote it).
    align : ``align_weight * (x_other - x_self) ** 2``: being beside the other
        costs, being in its lane does not (the highway robot's blocking term).
    heading : ``heading_weight * (heading_target - heading) ** 2``.
    target : ``target_weights . (position - target) ** 2``.
    """

    near_radius: float = 0.0
    near_weight: float = 0.0
    near_power: float = 1.0
    speed_axis: Point = (0.0, 1.0)
    speed_weight: float = 0.0
    speed_power: int = 1
    speed_scale: float = 1.0
    align_weight: float = 0.0
    heading_target: float = 0.0
    heading_weight: float = 0.0
    target: Point = (0.0, 0.0)
    target_weights: Point = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.speed_power not in (1, 2):
            raise ValueError("speed_power must be 1 or 2")
        if min(self.near_radius, self.near_weight, self.align_weight, self.heading_weight) < 0:
            raise ValueError("shaped cost weights and radii must be >= 0")

    def cost(
        self,
        own: np.ndarray,
        other: np.ndarray,
        spec: AgentSpec,
        distance: np.ndarray,
        near: bool = True,
    ) -> np.ndarray:
        """Per-second cost ``(...)`` of states ``own``, ``other`` ``(..., 4)`` (broadcast);
        ``near=False`` leaves out the near term (the task alone)."""
        task = self.task_cost(own, other, spec, distance.shape)
        return task + self.near_cost(distance) if near and self.near_weight else task

    def near_cost(self, distance: np.ndarray) -> np.ndarray:
        """The near term alone, ``(...)`` like ``distance``."""
        gap = np.maximum(0.0, self.near_radius - distance)
        return self.near_weight * (gap if self.near_power == 1 else gap**self.near_power)

    def task_cost(
        self, own: np.ndarray, other: np.ndarray, spec: AgentSpec, shape: tuple[int, ...]
    ) -> np.ndarray:
        """Every term but the near one, ``shape`` (the broadcast of the states' batch axes)."""
        # The agent's own terms first, at its own (smaller) shape; the pair term after.
        total: np.ndarray | float = 0.0
        if self.speed_weight:
            v = dynamics.velocity(own, spec) * self.speed_scale
            along = v[..., 0] * self.speed_axis[0] + v[..., 1] * self.speed_axis[1]
            total = total - self.speed_weight * (along if self.speed_power == 1 else along * along)
        if self.heading_weight:
            total = total + self.heading_weight * (self.heading_target - own[..., 2]) ** 2
        if any(self.target_weights):
            wx, wy = self.target_weights
            tx, ty = self.target
            total = total + wx * (own[..., 0] - tx) ** 2 + wy * (own[..., 1] - ty) ** 2
        if self.align_weight:
            total = total + self.align_weight * (other[..., 0] - own[..., 0]) ** 2
        return np.broadcast_to(total, shape)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def table(self) -> np.ndarray:
        """The weights as ``kernels.shaped_pairs`` reads them, (15,)."""
        return _table(self)


@functools.lru_cache(maxsize=64)
def _table(c: AgentCosts) -> np.ndarray:
    return np.array([
        c.near_radius, c.near_weight, c.near_power, c.speed_weight, c.speed_power,
        c.speed_scale, c.heading_target, c.heading_weight, c.align_weight, *c.target_weights,
        *c.speed_axis, *c.target,
    ], dtype=float)  # fmt: skip


@dataclass(frozen=True)
class ShapedCosts:
    """Both agents' shaped costs and where they come from."""

    robot: AgentCosts
    human: AgentCosts
    source: str

    def rewards(
        self,
        robot: np.ndarray,
        human: np.ndarray,
        robot_spec: AgentSpec,
        human_spec: AgentSpec,
        distance: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-step rewards ``(r_R, r_H)`` (minus the per-second costs) of states ``(..., 4)``,
        and the robot's task reward (``r_R`` without its near term); ``distance`` is the
        centres' (``world.centre_distance``) when the caller has it."""
        d = norm2(human[..., :2] - robot[..., :2]) if distance is None else distance
        task = -self.robot.task_cost(robot, human, robot_spec, d.shape)
        r_r = task - self.robot.near_cost(d) if self.robot.near_weight else task
        r_h = -self.human.cost(human, robot, human_spec, d)
        return r_r, r_h, task

    def pair_rewards(
        self,
        robot: np.ndarray,
        human: np.ndarray,
        robot_spec: AgentSpec,
        human_spec: AgentSpec,
        distance: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``rewards`` of every pair of robot ``(..., K, T, 4)`` and human ``(..., M, T, 4)``
        states, same leading axes, with their centre ``distance`` ``(..., K, M, T)``:
        compiled (``kernels.shaped_pairs``), bit for bit ``rewards`` broadcast."""
        lead, k, m, t = robot.shape[:-3], robot.shape[-3], human.shape[-3], robot.shape[-2]
        out = kernels.shaped_pairs(
            np.ascontiguousarray(robot, dtype=float).reshape(-1, k, t, 4),
            np.ascontiguousarray(human, dtype=float).reshape(-1, m, t, 4),
            np.ascontiguousarray(distance, dtype=float).reshape(-1, k, m, t),
            self.robot.table(), self.human.table(),
            robot_spec.kind == "car", human_spec.kind == "car",
        )  # fmt: skip
        r_r, r_h, task = (a.reshape(*lead, k, m, t) for a in out)
        return r_r, r_h, task

    def robot_task(self, robot: np.ndarray, human: np.ndarray, robot_spec: AgentSpec) -> np.ndarray:
        """The robot's per-step reward without its coordination (near) term, ``(...)``."""
        shape = np.broadcast_shapes(robot.shape[:-1], human.shape[:-1])
        return -self.robot.task_cost(robot, human, robot_spec, shape)

    def to_dict(self) -> dict[str, Any]:
        return {"robot": self.robot.to_dict(), "human": self.human.to_dict(), "source": self.source}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ShapedCosts:
        def agent(d: dict[str, Any]) -> AgentCosts:
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
            return AgentCosts(**values)

        return cls(agent(data["robot"]), agent(data["human"]), str(data["source"]))
