"""Baseline for ``influence bench sim``: the way an object-per-car simulator works.

One Python object per car, scalar math, a Python loop over worlds and over
steps, and a deep copy of the world for every rollout (as CARLO-style code
does before simulating a candidate). It computes the same dynamics, contact
and rewards as :mod:`server.sim`, so the benchmark can check the numbers.
"""

from __future__ import annotations

import copy
import math

from server.sim.agents import AgentSpec
from server.sim.scenarios.base import Scenario


class Car:
    def __init__(self, spec: AgentSpec, x: float, y: float, heading: float, speed: float) -> None:
        self.spec = spec
        self.x, self.y, self.heading, self.speed = x, y, heading, speed

    def tick(self, steer: float, accel: float, dt: float) -> None:
        s = self.spec
        steer = min(max(steer, -s.max_steer), s.max_steer)
        accel = min(max(accel, s.min_accel), s.max_accel)
        lr = s.length / 2.0
        beta = math.atan(math.tan(steer) * 0.5)
        new_speed = min(max(self.speed + accel * dt, s.min_speed), s.max_speed)
        dist = (self.speed + new_speed) * (0.5 * dt)
        dpsi = dist * math.sin(beta) / lr
        half = 0.5 * dpsi
        chord = dist * (math.sin(half) / half if half != 0.0 else 1.0)
        mid = self.heading + beta + half
        self.x += chord * math.cos(mid)
        self.y += chord * math.sin(mid)
        self.heading += dpsi
        self.speed = new_speed

    def corners(self) -> list[tuple[float, float]]:
        c, s = math.cos(self.heading), math.sin(self.heading)
        hl, hw = self.spec.length / 2, self.spec.width / 2
        return [
            (self.x + lx * c - ly * s, self.y + lx * s + ly * c)
            for lx, ly in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
        ]


def _overlap(a: Car, b: Car) -> bool:
    pa, pb = a.corners(), b.corners()
    for poly in (pa, pb):
        for i in range(4):
            ex, ey = poly[(i + 1) % 4][0] - poly[i][0], poly[(i + 1) % 4][1] - poly[i][1]
            nx, ny = -ey, ex
            proj_a = [px * nx + py * ny for px, py in pa]
            proj_b = [px * nx + py * ny for px, py in pb]
            if max(proj_a) <= min(proj_b) or max(proj_b) <= min(proj_a):
                return False
    return True


class World:
    def __init__(self, scenario: Scenario, robot: Car, human: Car) -> None:
        self.scenario, self.robot, self.human = scenario, robot, human

    def human_on_road(self) -> bool:
        return any(
            bool(shape.contains_point(self.human.x, self.human.y))
            for shape in _ShapeView.wrap(self.scenario)
        )

    def step(
        self, robot_u: tuple[float, float], human_u: tuple[float, float]
    ) -> tuple[float, float]:
        dt = self.scenario.dt
        self.robot.tick(*robot_u, dt)
        self.human.tick(*human_u, dt)
        hit = 1.0 if _overlap(self.robot, self.human) else 0.0
        off = 0.0 if self.human_on_road() else 1.0
        v = self.human.speed
        return -v - 10.0 * hit, v - 10.0 * off - 100.0 * hit


class _ShapeView:
    """Scalar point-in-shape tests over the scenario's road bricks."""

    def __init__(self, kind: str, params: tuple[float, float, float, float]) -> None:
        self.kind, self.params = kind, params

    def contains_point(self, x: float, y: float) -> bool:
        a, b, c, d = self.params
        if self.kind == "rect":
            return a <= x <= c and b <= y <= d
        r = math.hypot(x - a, y - b)
        return c <= r <= d

    @staticmethod
    def wrap(scenario: Scenario) -> list[_ShapeView]:
        return [_ShapeView(s.kind, s.params) for s in scenario.drivable]


def run_worlds(
    scenario: Scenario, starts: list[list[list[float]]], controls: list
) -> tuple[list[tuple[float, float]], list[list[float]]]:
    """Total (robot, human) reward and final (robot, human) state per world.

    ``controls[w][t]`` is ``((steer, accel), (steer, accel))`` for world ``w``, step ``t``.
    """
    totals, finals = [], []
    for w, start in enumerate(starts):
        template = World(scenario, Car(scenario.robot, *start[0]), Car(scenario.human, *start[1]))
        world = copy.deepcopy(template)  # the copy a candidate rollout takes
        r_total = h_total = 0.0
        for u_r, u_h in controls[w]:
            r, h = world.step(u_r, u_h)
            r_total += r
            h_total += h
        totals.append((r_total, h_total))
        finals.append(
            [
                world.robot.x,
                world.robot.y,
                world.robot.heading,
                world.robot.speed,
                world.human.x,
                world.human.y,
                world.human.heading,
                world.human.speed,
            ]
        )
    return totals, finals
