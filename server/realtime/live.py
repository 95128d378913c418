"""One live interaction, stepped by the server's clock: no I/O here, only the simulation.

The person's latest input is held between messages. Cars take
``{"steer": -1..1, "throttle": 0..1, "brake": 0..1}``; a walking person
(the drone crossing) takes a direction ``{"x": -1..1, "y": -1..1}`` or, from
a motion tracker, positions that replace the simulated ones. The robot's
control comes in at each step from its planner (``server.realtime.planning``,
outside this interpreter). Practice drives have no robot: it waits far off
the map and never moves.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from server.sim import world
from server.sim.agents import HUMAN, ROBOT
from server.sim.episode import Episode
from server.sim.scenarios.base import Scenario
from server.study.trial import TrialSpec, frames

AWAY = -1000.0  # where the robot waits during practice
WALK_RESPONSE_S = 0.25  # how quickly a walking person reaches the speed they want


def _number(msg: dict[str, Any], key: str, lo: float, hi: float) -> float:
    value = msg.get(key, 0.0)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{key} must be a number between {lo} and {hi}")
    return min(max(float(value), lo), hi)


def tracked_position(sc: Scenario, msg: dict[str, Any]) -> tuple[float, float]:
    """A tracker's position message as metres in the world frame; ValueError if it is not one."""
    if sc.human.kind == "car":
        raise ValueError("tracked positions are for the walking person (the drone crossing)")
    w, h = sc.world
    return _number(msg, "x", 0, w), _number(msg, "y", 0, h)


class LiveTrial:
    def __init__(self, sc: Scenario, seed: int, spec: TrialSpec | None) -> None:
        """``spec`` None: a practice drive without the robot."""
        self.sc, self.spec = sc, spec
        self.start = sc.sample_initial(np.random.default_rng(seed))
        if spec is None:
            self.start[ROBOT, :2] = AWAY
            self.start[ROBOT, 2 if sc.robot.kind == "point" else 3 :] = 0.0  # standing still
        self.states = [self.start]
        self.controls: list[np.ndarray] = []
        self.tick_ms: list[float] = []
        self.late = 0
        self.command = np.zeros(2)  # the person's latest input, as (steer, accel) or direction
        self.tracked: tuple[float, float] | None = None

    # -- input ----------------------------------------------------------------------
    def set_input(self, msg: dict[str, Any]) -> None:
        """Take a control message; raises ValueError on a malformed one."""
        if self.sc.human.kind == "car":
            spec = self.sc.human
            steer = _number(msg, "steer", -1.0, 1.0)
            throttle, brake = _number(msg, "throttle", 0, 1), _number(msg, "brake", 0, 1)
            accel = throttle * spec.max_accel + brake * spec.min_accel
            self.command = np.array([steer * spec.max_steer, accel])
        else:
            direction = np.array([_number(msg, "x", -1, 1), _number(msg, "y", -1, 1)])
            norm = float(np.hypot(*direction))
            self.command = direction / norm if norm > 1 else direction

    def set_tracked(self, msg: dict[str, Any]) -> None:
        """A tracked position (metres, world frame) for the walking person."""
        self.tracked = tracked_position(self.sc, msg)

    # -- stepping ---------------------------------------------------------------------
    @property
    def step_index(self) -> int:
        return len(self.controls)

    @property
    def done(self) -> bool:
        return self.step_index >= self.sc.steps

    def human_control(self) -> np.ndarray:
        s = self.states[-1][HUMAN]
        if self.sc.human.kind == "car":
            return self.command
        spec = self.sc.human
        wanted = self.command * spec.max_speed
        return np.clip((wanted - s[2:]) / WALK_RESPONSE_S, -spec.max_accel, spec.max_accel)

    def step(self, u_robot: np.ndarray, tick_ms: float, late: bool) -> list[list[float]]:
        """Advance one control step; returns the new frame for the page."""
        s = self.states[-1]
        u = np.stack([u_robot, self.human_control()])
        nxt = world.step_worlds(self.sc, s, u)  # the live loop's step: its robot acted already
        if self.tracked is not None:  # the tracker's position replaces the simulated one
            x, y = self.tracked
            v = (np.array([x, y]) - s[HUMAN, :2]) / self.sc.dt
            u[HUMAN] = (v - s[HUMAN, 2:]) / self.sc.dt
            nxt[HUMAN] = [x, y, v[0], v[1]]
        self.states.append(nxt)
        self.controls.append(u)
        self.tick_ms.append(round(tick_ms, 2))
        self.late += int(late)
        return self.frame()

    def frame(self) -> list[list[float]]:
        return frames(self.sc, np.asarray(self.states[-1:]))[0]

    def result(self, memory_after: dict[str, Any]) -> Episode:
        """The drive so far, at full precision (``influence replay`` plans again from these
        very states), with the robot's memory after it (its planning process has it)."""
        return Episode.measured(
            self.sc, self.states, np.asarray(self.controls).reshape(-1, 2, 2),
            robot_memory_before=self.spec and self.spec.memory, robot_memory_after=memory_after,
        )  # fmt: skip
