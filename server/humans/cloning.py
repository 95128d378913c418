"""Behavior Cloning humans: a linear policy from state features to the human's controls.

The features are taken in the human car's own frame (its route, its
heading), so one policy drives any road: speed; lateral offset from and
heading error to its lane's centre line; the robot's position ahead and to
the side; the closing speed; and a "blocking" term that is 1 when the robot
is close ahead in the human's path and fades with distance. Controls are
(steering, acceleration), clipped to the car's bounds. Fitting is ridge
regression (numpy only).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from server.humans.base import Memory, Moment, Response, SimulatedHuman
from server.humans.scripted import ScriptedHuman
from server.planners.config import PlannerConfig
from server.sim import dynamics, world
from server.sim.agents import HUMAN, ROBOT
from server.sim.fastmath import clip
from server.sim.scenarios.base import Scenario

FEATURES = (
    "bias",
    "speed",
    "lateral",
    "heading_error",
    "robot_ahead",
    "robot_side",
    "closing_speed",
    "blocking",
    "blocking_speed",
)
MODELS = Path(__file__).with_name("models")


def _lane_frame(route: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed lateral offset (left positive) from polyline ``route`` (P, 2) and its tangent
    angle at the nearest point, for positions ``(B, 2)``."""
    a, b = route[:-1], route[1:]
    seg = b - a
    length2 = (seg * seg).sum(-1)
    rel = xy[:, None, :] - a[None]
    s = np.clip((rel * seg[None]).sum(-1) / length2[None], 0.0, 1.0)
    near = a[None] + s[..., None] * seg[None]
    d2 = ((xy[:, None, :] - near) ** 2).sum(-1)
    k = d2.argmin(axis=1)
    tangent = seg[k] / np.sqrt(length2[k])[:, None]
    off = xy - near[np.arange(len(xy)), k]
    lateral = tangent[:, 0] * off[:, 1] - tangent[:, 1] * off[:, 0]
    return lateral, np.arctan2(tangent[:, 1], tangent[:, 0])


def features(scenario: Scenario, states: np.ndarray) -> np.ndarray:
    """Features ``(B, F)`` of joint states ``(B, 2, 4)`` (cars only), in ``FEATURES`` order."""
    if scenario.human.kind != "car":
        raise ValueError("behavior cloning drives cars; the drone scenario's human walks")
    states = np.asarray(states, dtype=float)
    h, r = states[:, HUMAN], states[:, ROBOT]
    lateral, lane_heading = _lane_frame(scenario.route("human"), h[:, :2])
    err = np.angle(np.exp(1j * (h[:, 2] - lane_heading)))
    c, s = np.cos(h[:, 2]), np.sin(h[:, 2])
    d = r[:, :2] - h[:, :2]
    ahead = c * d[:, 0] + s * d[:, 1]
    side = -s * d[:, 0] + c * d[:, 1]
    blocking = np.exp(-np.maximum(ahead, 0.0) / 15.0) * np.exp(-((side / 4.0) ** 2)) * (ahead > -4)
    return np.stack(
        [
            np.ones(len(h)),
            h[:, 3],
            lateral,
            err,
            ahead,
            side,
            h[:, 3] - r[:, 3],
            blocking,
            blocking * h[:, 3],
        ],
        axis=1,
    )


def fit(x: np.ndarray, u: np.ndarray, ridge: float = 1e-3) -> np.ndarray:
    """Ridge regression weights ``(F, 2)`` of controls ``(N, 2)`` on features ``(N, F)``.

    Columns are scaled to unit RMS first, so one ridge weight suits every feature.
    """
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    if len(x) < x.shape[1]:
        raise ValueError(f"need at least {x.shape[1]} samples to fit {x.shape[1]} weights")
    scale = np.sqrt((x * x).mean(axis=0))
    scale[scale == 0] = 1.0
    z = x / scale
    a = z.T @ z + ridge * len(z) * np.eye(z.shape[1])
    return np.linalg.solve(a, z.T @ u) / scale[:, None]


@dataclass
class ClonedPolicy:
    """A fitted policy and where its data came from."""

    weights: np.ndarray  # (F, 2)
    meta: dict[str, Any] = field(default_factory=dict)

    def control(self, scenario: Scenario, states: np.ndarray) -> np.ndarray:
        """Controls ``(B, 2)`` for joint states ``(B, 2, 4)``, within the car's bounds."""
        spec = scenario.human
        u = features(scenario, states) @ self.weights
        lo = np.array([-spec.max_steer, spec.min_accel])
        hi = np.array([spec.max_steer, spec.max_accel])
        return clip(u, lo, hi)

    def to_dict(self) -> dict[str, Any]:
        return {
            "features": list(FEATURES),
            "weights": self.weights.round(8).tolist(),
            "meta": self.meta,
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> ClonedPolicy:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        if data.get("features") != list(FEATURES):
            raise ValueError(f"{path}: not a behavior-cloning model of this version's features")
        return cls(np.asarray(data["weights"], dtype=float), data.get("meta", {}))


class ClonedHuman(SimulatedHuman):
    """Drives by its cloned policy every control step; it does not model the robot.

    For the online choice it imagines the next seconds under its own policy,
    the robot keeping its speed and heading, and picks the choice whose
    manoeuvre, against the same robot, comes nearest to what it would do.
    """

    name = "bc"

    def __init__(
        self,
        scenario: Scenario,
        config: PlannerConfig | None = None,
        policy: ClonedPolicy | None = None,
    ) -> None:
        super().__init__(scenario, config)
        if policy is None:
            raise ValueError("a cloned human needs a policy (ClonedPolicy.load(path))")
        self.policy = policy

    def act(
        self, now: Moment, memory: Memory, rng: np.random.Generator
    ) -> tuple[np.ndarray, Memory]:
        """Its policy's control now (it has no manoeuvres to choose among)."""
        return self.policy.control(self.scenario, now.state[None])[0], memory

    def choose(
        self, state: np.ndarray, memory: Memory, rng: np.random.Generator, t: int
    ) -> tuple[str, Memory]:
        """The choice whose manoeuvre is nearest (mean distance of the car) to its policy's."""
        own = self.respond(Moment(state, t), memory, rng)
        robot = own.robot_states
        gaps = {}
        for choice in self.scenario.maneuvers:
            driver = ScriptedHuman(self.scenario, choice, state)
            human = [np.asarray(state[HUMAN], dtype=float)]
            for k in range(len(robot) - 1):  # the look-ahead's 10 planning steps
                u = driver.control(np.stack([robot[k], human[-1]]), k * self.model.dt)
                human.append(dynamics.step(human[-1], u, self.model.dt, self.model.human))
            path = np.asarray(human)[:, :2]
            gaps[choice] = float(np.hypot(*(path - own.human_states[:, :2]).T).mean())
        return min(gaps, key=gaps.__getitem__), memory

    def respond(self, now: Moment, memory: Memory, rng: np.random.Generator) -> Response:
        sc = self.scenario
        s = np.asarray(now.state, dtype=float)
        states, actions = [s], []
        for _ in range(self.horizon * self.stride):
            u_h = self.policy.control(sc, s[None])[0]
            u = np.zeros((2, 2))
            u[HUMAN] = u_h
            s = world.step_worlds(sc, s, u)
            states.append(s)
            actions.append(u_h)
        traj = np.asarray(states)[:: self.stride]
        return Response(np.asarray(actions)[:: self.stride], traj[:, HUMAN], traj[:, ROBOT], "bc")


def shipped(name: str) -> ClonedPolicy:
    """A model shipped with the platform (``server/humans/models/<name>.json``)."""
    return ClonedPolicy.load(MODELS / f"{name}.json")
