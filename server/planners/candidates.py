"""Candidate manoeuvres: each agent's routes crossed with its target speeds, as action sequences."""

from __future__ import annotations

import dataclasses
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

    controls : (K, H, 2); states : (K, H + 1, 4), index 0 the current state.
    """

    controls: np.ndarray
    states: np.ndarray
    labels: tuple[str, ...]


def generate(
    model: Scenario,
    tables: ManeuverTables,
    state: np.ndarray,
    horizon: int,
    human_delay: int = 0,
) -> tuple[Candidates, Candidates]:
    """Track every robot and human manoeuvre for ``horizon`` steps of ``model.dt``.

    ``state`` is the joint ``(2, 4)`` state; for its first ``human_delay``
    steps every human manoeuvre holds the human's current speed (its
    reaction time). When both agents share a body
    and bounds, one batched call tracks both sets (per-call numpy overhead,
    not arithmetic, is what a planning step costs at these batch sizes).
    """
    robot_t, human_t = tables.robot, tables.human
    robot_speeds = np.repeat(robot_t.speeds[:, None], horizon, axis=1)
    human_speeds = np.repeat(human_t.speeds[:, None], horizon, axis=1)
    human_speeds[:, :human_delay] = _speed(state[HUMAN], model.human)
    joint = _joint_body(model.robot, model.human)
    if joint is not None:
        routes, idx = tables.joint_routes, tables.joint_idx
        k = len(robot_t.route_idx)
        start = np.concatenate(
            [np.repeat(state[None, ROBOT], k, 0), np.repeat(state[None, HUMAN], len(idx) - k, 0)]
        )
        speeds = np.concatenate([robot_speeds, human_speeds])
        bounds = None
        if model.robot != model.human:  # one body, two speed ranges: bounds per manoeuvre
            n = len(idx) - k
            lo = np.concatenate(
                [np.full(k, model.robot.min_speed), np.full(n, model.human.min_speed)]
            )
            hi = np.concatenate(
                [np.full(k, model.robot.max_speed), np.full(n, model.human.max_speed)]
            )
            bounds = (lo, hi)
        u, x = track(joint, start, routes, idx, speeds, horizon, model.dt, speed_bounds=bounds)
        return Candidates(u[:k], x[:k], robot_t.labels), Candidates(u[k:], x[k:], human_t.labels)
    out = []
    for agent, table, speeds in ((ROBOT, robot_t, robot_speeds), (HUMAN, human_t, human_speeds)):
        u, x = track(
            model.agents[agent], state[agent], table.routes, table.route_idx, speeds,
            horizon, model.dt,
        )  # fmt: skip
        out.append(Candidates(u, x, table.labels))
    return out[0], out[1]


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


def _speed(state: np.ndarray, spec: AgentSpec) -> float:
    """Signed speed of a car, speed of a point mass."""
    return float(state[3]) if spec.kind == "car" else float(np.hypot(state[2], state[3]))
