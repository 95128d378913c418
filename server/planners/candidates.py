"""Candidate manoeuvres: each agent's routes crossed with its target speeds, as action sequences."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from server.sim.agents import HUMAN, ROBOT, AgentSpec
from server.sim.scenarios.base import Scenario
from server.sim.tracking import RouteSet, track


@dataclass(frozen=True)
class ManeuverTable:
    """The manoeuvres of one agent in one scenario: ``K`` (route, speed) pairs."""

    routes: RouteSet
    route_idx: np.ndarray  # (K,)
    speeds: np.ndarray  # (K,)
    labels: tuple[str, ...]

    @classmethod
    def of(cls, scenario: Scenario, agent: str) -> ManeuverTable:
        names = list(scenario.routes[agent])
        speeds = scenario.maneuver_speeds.get(agent)
        if not speeds:
            raise ValueError(f"scenario {scenario.name!r} has no maneuver_speeds for {agent}")
        routes = RouteSet([scenario.route(agent, n) for n in names])
        idx = np.repeat(np.arange(len(names)), len(speeds))
        sp = np.tile(np.asarray(speeds, float), len(names))
        labels = tuple(f"{names[i]}@{v:g}" for i, v in zip(idx, sp, strict=True))
        return cls(routes, idx, sp, labels)


@dataclass(frozen=True)
class ManeuverTables:
    """Both agents' tables, plus their routes joined for one batched tracking call."""

    robot: ManeuverTable
    human: ManeuverTable
    joint_routes: RouteSet
    joint_idx: np.ndarray

    @classmethod
    def of(
        cls, scenario: Scenario, human_speeds: tuple[float, ...] | None = None
    ) -> ManeuverTables:
        robot = ManeuverTable.of(scenario, "robot")
        if human_speeds is not None:
            scenario = dataclasses.replace(
                scenario, maneuver_speeds={**scenario.maneuver_speeds, "human": human_speeds}
            )
        human = ManeuverTable.of(scenario, "human")
        joint = RouteSet.concat(robot.routes, human.routes)
        idx = np.concatenate([robot.route_idx, human.route_idx + len(robot.routes.points)])
        return cls(robot, human, joint, idx)


@dataclass(frozen=True)
class Candidates:
    """``K`` action sequences of one agent and the trajectories they produce.

    controls : (..., K, H, 2); states : (..., K, H + 1, 4), index 0 the current state;
    leading axes ``...`` when several worlds' candidates are generated at once.
    """

    controls: np.ndarray
    states: np.ndarray
    labels: tuple[str, ...]

    def world(self, b: int) -> Candidates:
        """World ``b``'s candidates of a batch."""
        return Candidates(self.controls[b], self.states[b], self.labels)


def generate(
    model: Scenario,
    tables: ManeuverTables,
    state: np.ndarray,
    horizon: int,
    human_delay: int = 0,
) -> tuple[Candidates, Candidates]:
    """Track every robot and human manoeuvre for ``horizon`` steps of ``model.dt``.

    ``state`` is the joint ``(2, 4)`` state, or ``(B, 2, 4)`` for ``B`` worlds at
    once (then each result has a leading ``B`` axis). For its first
    ``human_delay`` steps every human manoeuvre holds the human's current
    speed (its reaction time).
    """
    robot, (human,) = generate_sets(model, tables, state, horizon, (human_delay,))
    return robot, human


def generate_sets(
    model: Scenario,
    tables: ManeuverTables,
    state: np.ndarray,
    horizon: int,
    human_delays: tuple[int, ...],
) -> tuple[Candidates, list[Candidates]]:
    """The robot's candidates and one human set per reaction delay, in as few calls as can be.

    Per-call numpy overhead, not arithmetic, is what a planning step costs at
    these sizes, so every world's robot and human manoeuvres are tracked in
    one call when both agents share a body (speed limits may differ: they go
    per manoeuvre).
    """
    state = np.asarray(state, dtype=float)
    single = state.ndim == 2
    states = state[None] if single else state
    b, h = len(states), horizon
    robot_t, human_t = tables.robot, tables.human
    k, m, d = len(robot_t.route_idx), len(human_t.route_idx), len(human_delays)
    robot_speeds = np.broadcast_to(robot_t.speeds[None, :, None], (b, k, h))
    human_speeds = np.broadcast_to(human_t.speeds[None, None, :, None], (b, d, m, h)).copy()
    now = _speeds(states[:, HUMAN], model.human)  # (B,)
    for j, delay in enumerate(human_delays):
        human_speeds[:, j, :, :delay] = now[:, None, None]
    robot_start = np.broadcast_to(states[:, None, ROBOT], (b, k, 4))
    human_start = np.broadcast_to(states[:, None, None, HUMAN], (b, d, m, 4))
    joint = _joint_body(model.robot, model.human)
    if joint is not None:
        idx = np.concatenate(
            [robot_t.route_idx, np.tile(human_t.route_idx + len(robot_t.routes.points), d)]
        )
        rows = k + d * m
        start = np.concatenate([robot_start, human_start.reshape(b, d * m, 4)], axis=1)
        speeds = np.concatenate([robot_speeds, human_speeds.reshape(b, d * m, h)], axis=1)
        bounds = None
        if model.robot != model.human:  # one body, two speed ranges: bounds per manoeuvre
            lo, hi = _speed_bounds(model.robot, model.human, k, d * m)
            bounds = (np.tile(lo, b), np.tile(hi, b))
        u, x = track(
            joint, start.reshape(b * rows, 4), tables.joint_routes, np.tile(idx, b),
            speeds.reshape(b * rows, h), h, model.dt, speed_bounds=bounds,
        )  # fmt: skip
        u, x = u.reshape(b, rows, h, 2), x.reshape(b, rows, h + 1, 4)
        robot_u, robot_x = u[:, :k], x[:, :k]
        human_u = u[:, k:].reshape(b, d, m, h, 2)
        human_x = x[:, k:].reshape(b, d, m, h + 1, 4)
    else:
        robot_u, robot_x = track(
            model.robot, robot_start.reshape(b * k, 4), robot_t.routes,
            np.tile(robot_t.route_idx, b), robot_speeds.reshape(b * k, h), h, model.dt,
        )  # fmt: skip
        robot_u, robot_x = robot_u.reshape(b, k, h, 2), robot_x.reshape(b, k, h + 1, 4)
        human_u, human_x = track(
            model.human, human_start.reshape(b * d * m, 4), human_t.routes,
            np.tile(human_t.route_idx, b * d), human_speeds.reshape(b * d * m, h), h, model.dt,
        )  # fmt: skip
        human_u = human_u.reshape(b, d, m, h, 2)
        human_x = human_x.reshape(b, d, m, h + 1, 4)
    if single:
        robot_u, robot_x, human_u, human_x = robot_u[0], robot_x[0], human_u[0], human_x[0]
    robot = Candidates(robot_u, robot_x, robot_t.labels)
    humans = [
        Candidates(human_u[..., j, :, :, :], human_x[..., j, :, :, :], human_t.labels)
        for j in range(d)
    ]
    return robot, humans


@functools.lru_cache(maxsize=64)
def _speed_bounds(
    robot: AgentSpec, human: AgentSpec, k: int, m: int
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest speeds ``(k + m,)`` of ``k`` robot then ``m`` human manoeuvres
    (cached: a plan asks for the same every step; callers only read them)."""
    counts = [k, m]
    lo = np.repeat(np.array([robot.min_speed, human.min_speed], dtype=float), counts)
    hi = np.repeat(np.array([robot.max_speed, human.max_speed], dtype=float), counts)
    return lo, hi


@functools.lru_cache(maxsize=64)  # a dataclass comparison and two replaces, every plan
def _joint_body(robot: AgentSpec, human: AgentSpec) -> AgentSpec | None:
    """A spec both agents can be tracked under in one call (cars alike but for their speed
    limits, which then go per manoeuvre), or None."""
    if robot == human:
        return robot
    if (
        robot.kind == human.kind == "car"
        and dataclasses.replace(robot, min_speed=human.min_speed, max_speed=human.max_speed)
        == human
    ):
        return dataclasses.replace(
            human,
            min_speed=min(robot.min_speed, human.min_speed),
            max_speed=max(robot.max_speed, human.max_speed),
        )
    return None


def _speeds(states: np.ndarray, spec: AgentSpec) -> np.ndarray:
    """Signed speed of cars, speed of point masses, for agent states ``(B, 4)``."""
    return states[:, 3] if spec.kind == "car" else np.hypot(states[:, 2], states[:, 3])
