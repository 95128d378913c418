"""A scenario is data: geometry, bodies, start ranges, routes and how it is scored.

Everything a planner, the study engine or the browser needs to know about a
road setting lives in one :class:`Scenario`; the browser receives it as JSON
(:meth:`Scenario.to_dict`), and :meth:`Scenario.from_dict` reads it back.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from server.registry import Registry
from server.sim.agents import AGENTS, HUMAN, ROBOT, AgentSpec
from server.sim.geometry import Shape
from server.sim.shaped import ShapedCosts

Point = tuple[float, float]
Polyline = tuple[Point, ...]


@dataclass(frozen=True)
class LaneMark:
    """A painted line for drawing only (no effect on the simulation)."""

    points: Polyline
    dashed: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {"points": [list(p) for p in self.points], "dashed": self.dashed}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LaneMark:
        return cls(points=_polyline(data["points"]), dashed=bool(data["dashed"]))


@dataclass(frozen=True)
class Maneuver:
    """How the human car carries out one online choice ("yield" or "pass").

    It follows ``route`` (a human route; ``"clear"``: whichever human route
    is farthest from the robot when the choice is made) at target ``speed``.
    With ``follow_gap_s`` it keeps that time gap behind the robot whenever
    the robot is ahead in its path. ``then_speed`` takes over once the robot
    has cleared the conflict zone, or after ``patience_s`` seconds of waiting.
    Whatever the manoeuvre, a last-moment emergency response avoids contact
    where it can (see ``server.humans.scripted``).
    """

    speed: float
    route: str = ""
    follow_gap_s: float | None = None
    then_speed: float | None = None
    patience_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "speed": self.speed,
            "route": self.route,
            "follow_gap_s": self.follow_gap_s,
            "then_speed": self.then_speed,
            "patience_s": self.patience_s,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Maneuver:
        return cls(**data)


@dataclass(frozen=True)
class Nominal:
    """What an agent would do on its own: a route (by name) at a speed (None: its start speed)."""

    route: str
    speed: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"route": self.route, "speed": self.speed}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Nominal:
        return cls(**data)


@dataclass(frozen=True)
class Scenario:
    """One interaction setting between a robot and a human.

    Coordinates are metres in a world frame with ``y`` pointing up the
    screen; ``ppm`` converts to pixels at the edges only.

    ``start_low`` / ``start_high`` bound the uniformly sampled start state of
    each agent, ``[agent][component]`` with agents ordered (robot, human).
    ``conflict`` is the contested space. With ``first_rule="zone"`` whoever
    enters it first went first; with ``"lane"`` (the highway, where the
    conflict is the human's lane) the human went first if it ends ahead of
    the robot, the robot if it ends ahead inside the contested lane, and
    nobody otherwise. ``robot_ahead`` asserts that every sampled start has
    the robot ahead of the human along ``progress_axis``. A planner's
    candidate manoeuvres are each agent's ``routes`` crossed with its
    ``maneuver_speeds`` (target speeds in m/s; negative backs up along the route).

    ``nominal`` is what each agent would do on its own (its route and speed):
    a setting is a real conflict when the two nominal motions meet.
    ``maneuvers`` says how the human car carries out each online choice,
    ``influence`` what the robot's influence attempt in the clip looks like
    (``"merge"``: it moves towards the human's lane; ``"claim"``: it holds
    or gains the lead into the conflict zone), and ``reward_sets`` the
    shaped costs a planner may plan with instead of the paper's rewards
    (``ground`` and ``robot_noun``: what the pages draw and call the robot);
    ``default_rewards`` is the set a planner uses unless told otherwise.
    """

    name: str
    title: str
    reward: Literal["driving", "drone"]
    world: tuple[float, float]
    ppm: float
    dt: float
    steps: int
    clip_steps: int
    agents: tuple[AgentSpec, AgentSpec]
    start_low: tuple[tuple[float, ...], tuple[float, ...]]
    start_high: tuple[tuple[float, ...], tuple[float, ...]]
    drivable: tuple[Shape, ...]
    progress_axis: Point = (0.0, 1.0)
    robot_forward: Point = (0.0, 1.0)
    conflict: Shape | None = None
    robot_ahead: bool = False
    lane_marks: tuple[LaneMark, ...] = ()
    routes: dict[str, dict[str, Polyline]] = field(default_factory=dict)
    maneuver_speeds: dict[str, tuple[float, ...]] = field(default_factory=dict)
    choices: dict[str, str] = field(default_factory=dict)
    first_rule: Literal["zone", "lane"] = "zone"
    nominal: dict[str, Nominal] = field(default_factory=dict)
    maneuvers: dict[str, Maneuver] = field(default_factory=dict)
    influence: Literal["merge", "claim"] = "claim"
    reward_sets: dict[str, ShapedCosts] = field(default_factory=dict)
    default_rewards: str = "paper"
    # What the pages draw and say: a road on grass or a room's floor; what the robot is.
    ground: Literal["road", "floor"] = "road"
    robot_noun: str = "autonomous car"

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.start_low, float), np.asarray(self.start_high, float)
        if lo.shape != (2, 4) or hi.shape != (2, 4):
            raise ValueError(f"{self.name}: start ranges must be 2 agents x 4 components")
        if np.any(hi < lo):
            raise ValueError(f"{self.name}: start_high must be >= start_low everywhere")
        if not (0 < self.clip_steps <= self.steps):
            raise ValueError(f"{self.name}: need 0 < clip_steps <= steps")
        if self.dt <= 0 or self.ppm <= 0:
            raise ValueError(f"{self.name}: dt and ppm must be positive")
        if self.robot_ahead:
            axis = np.asarray(self.progress_axis)
            # Minimum of a linear function over a box is at a corner: check the worst case.
            worst_robot = np.minimum(lo[ROBOT, :2] * axis, hi[ROBOT, :2] * axis).sum()
            best_human = np.maximum(lo[HUMAN, :2] * axis, hi[HUMAN, :2] * axis).sum()
            if worst_robot <= best_human:
                raise ValueError(f"{self.name}: start ranges do not keep the robot ahead")
        for table in (self.routes, self.maneuver_speeds, self.nominal):
            for agent in table:
                if agent not in AGENTS:
                    raise ValueError(f"{self.name}: tables are keyed by {AGENTS}, not {agent!r}")
        for agent, nominal in self.nominal.items():
            if nominal.route not in self.routes.get(agent, {}):
                raise ValueError(
                    f"{self.name}: nominal route {nominal.route!r} is not a {agent} route"
                )
        if set(self.maneuvers) - set(self.choices):
            raise ValueError(f"{self.name}: every manoeuvre must be one of the choices")
        for m in self.maneuvers.values():
            if m.route not in ("", "clear") and m.route not in self.routes.get("human", {}):
                raise ValueError(f"{self.name}: manoeuvre route {m.route!r} is not a human route")
        if self.first_rule == "lane" and self.conflict is None:
            raise ValueError(f"{self.name}: first_rule 'lane' needs the contested lane as conflict")
        if "paper" in self.reward_sets:
            raise ValueError(
                f"{self.name}: 'paper' names the paper's own rewards; pick another name"
            )
        if self.default_rewards != "paper" and self.default_rewards not in self.reward_sets:
            raise ValueError(f"{self.name}: default_rewards {self.default_rewards!r} is not a set")

    @property
    def robot(self) -> AgentSpec:
        return self.agents[ROBOT]

    @property
    def human(self) -> AgentSpec:
        return self.agents[HUMAN]

    def sample_initial(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        """Seeded start states: ``(2, 4)`` if ``n`` is None, else ``(n, 2, 4)``.

        One draw of ``n`` consumes the generator exactly as ``n`` draws of one,
        so batched and single sampling agree state for state.
        """
        size = (2, 4) if n is None else (n, 2, 4)
        return rng.uniform(np.asarray(self.start_low), np.asarray(self.start_high), size=size)

    def reward_set(self, name: str | None) -> ShapedCosts | None:
        """The shaped costs named ``name`` (None: ``default_rewards``); None for ``"paper"``."""
        name = self.default_rewards if name is None else name
        if name == "paper":
            return None
        try:
            return self.reward_sets[name]
        except KeyError:
            known = ", ".join(["paper", *self.reward_sets])
            raise ValueError(f"{self.name} has no reward set {name!r}; it has: {known}") from None

    def route(self, agent: str, name: str | None = None) -> np.ndarray:
        """A route polyline ``(P, 2)``; the agent's first route when ``name`` is None."""
        routes = self.routes[agent]
        return np.asarray(routes[name if name is not None else next(iter(routes))], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (the geometry the browser draws, and everything else)."""
        return {
            "name": self.name,
            "title": self.title,
            "reward": self.reward,
            "world": list(self.world),
            "ppm": self.ppm,
            "dt": self.dt,
            "steps": self.steps,
            "clip_steps": self.clip_steps,
            "agents": {
                name: spec.to_dict() for name, spec in zip(AGENTS, self.agents, strict=True)
            },
            "start_low": [list(r) for r in self.start_low],
            "start_high": [list(r) for r in self.start_high],
            "drivable": [s.to_dict() for s in self.drivable],
            "progress_axis": list(self.progress_axis),
            "robot_forward": list(self.robot_forward),
            "conflict": None if self.conflict is None else self.conflict.to_dict(),
            "robot_ahead": self.robot_ahead,
            "lane_marks": [m.to_dict() for m in self.lane_marks],
            "routes": {
                agent: {name: [list(p) for p in line] for name, line in routes.items()}
                for agent, routes in self.routes.items()
            },
            "maneuver_speeds": {a: list(v) for a, v in self.maneuver_speeds.items()},
            "choices": dict(self.choices),
            "first_rule": self.first_rule,
            "nominal": {a: n.to_dict() for a, n in self.nominal.items()},
            "maneuvers": {c: m.to_dict() for c, m in self.maneuvers.items()},
            "influence": self.influence,
            "reward_sets": {k: v.to_dict() for k, v in self.reward_sets.items()},
            "default_rewards": self.default_rewards,
            "ground": self.ground,
            "robot_noun": self.robot_noun,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown scenario fields: {sorted(unknown)}")
        return cls(
            name=data["name"],
            title=data["title"],
            reward=data["reward"],
            world=_point(data["world"]),
            ppm=float(data["ppm"]),
            dt=float(data["dt"]),
            steps=int(data["steps"]),
            clip_steps=int(data["clip_steps"]),
            agents=tuple(AgentSpec.from_dict(data["agents"][a]) for a in AGENTS),  # type: ignore[arg-type]
            start_low=tuple(tuple(float(v) for v in r) for r in data["start_low"]),  # type: ignore[arg-type]
            start_high=tuple(tuple(float(v) for v in r) for r in data["start_high"]),  # type: ignore[arg-type]
            drivable=tuple(Shape.from_dict(s) for s in data["drivable"]),
            progress_axis=_point(data["progress_axis"]),
            robot_forward=_point(data["robot_forward"]),
            conflict=None if data["conflict"] is None else Shape.from_dict(data["conflict"]),
            robot_ahead=bool(data["robot_ahead"]),
            lane_marks=tuple(LaneMark.from_dict(m) for m in data["lane_marks"]),
            routes={
                agent: {name: _polyline(line) for name, line in routes.items()}
                for agent, routes in data["routes"].items()
            },
            maneuver_speeds={
                a: tuple(float(x) for x in v) for a, v in data.get("maneuver_speeds", {}).items()
            },
            choices=dict(data["choices"]),
            first_rule=data.get("first_rule", "zone"),
            nominal={a: Nominal.from_dict(n) for a, n in data.get("nominal", {}).items()},
            maneuvers={c: Maneuver.from_dict(m) for c, m in data.get("maneuvers", {}).items()},
            influence=data.get("influence", "claim"),
            reward_sets={
                k: ShapedCosts.from_dict(v) for k, v in data.get("reward_sets", {}).items()
            },
            default_rewards=data.get("default_rewards", "paper"),
            ground=data.get("ground", "road"),
            robot_noun=str(data.get("robot_noun", "autonomous car")),
        )

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        return cls.from_dict(json.loads(text))


def _point(values: Any) -> Point:
    x, y = values
    return (float(x), float(y))


def _polyline(points: Any) -> Polyline:
    return tuple(_point(p) for p in points)


def arc(center: Point, radius: float, start_deg: float, end_deg: float, n: int = 24) -> Polyline:
    """Points along a circular arc, counter-clockwise when ``end_deg > start_deg``."""
    angles = np.radians(np.linspace(start_deg, end_deg, n))
    return tuple(
        (float(center[0] + radius * np.cos(a)), float(center[1] + radius * np.sin(a)))
        for a in angles
    )


def _named_as_registered(name: str, scenario: Scenario) -> None:
    if name != scenario.name:
        raise ValueError(f"scenario registered as {name!r} is named {scenario.name!r}")


_REGISTRY: Registry[Scenario] = Registry("scenario", _named_as_registered)


def register(name: str, scenario: Scenario) -> Scenario:
    """Make ``scenario`` available under ``name`` to the CLI, studies and pages."""
    return _REGISTRY.register(name, scenario)


def get(name: str) -> Scenario:
    return _REGISTRY.get(name)


def names() -> list[str]:
    return _REGISTRY.names()
