"""How a simulated online participant's car carries out "yield" or "pass".

Everything per setting is data on the scenario (``Scenario.maneuvers``): the
route, the target speed, whether to keep a time gap behind the robot, and
what to do once the robot has cleared the conflict zone. On top of any
manoeuvre sits a last-moment emergency response, as a driver's: when the
cars would touch within a second, the car brakes, or keeps going if only
that avoids the contact.
"""

from __future__ import annotations

import functools

import numpy as np

from server.sim import controllers, dynamics, kernels, world
from server.sim.agents import HUMAN, ROBOT, AgentSpec
from server.sim.fastmath import norm2
from server.sim.scenarios.base import Maneuver, Scenario

EMERGENCY_HORIZON_S = 0.3
EMERGENCY_MARGIN = 0.5  # metres on every side of both bodies
EMERGENCY_STEPS = 3
FOLLOW_GAIN = 0.5  # 1/s: how firmly a following car closes on its chosen gap
FOLLOW_MIN_GAP = 3.0  # metres kept between bumpers when both stand still
CLEAR_LOOKAHEAD_S = 2.0  # how far ahead a passing driver reads where the robot is going


def maneuver(sc: Scenario, choice: str) -> Maneuver:
    try:
        return sc.maneuvers[choice]
    except KeyError:
        raise ValueError(
            f"{sc.name} has no manoeuvre for {choice!r}; it has {', '.join(sc.maneuvers)}"
        ) from None


def human_route(sc: Scenario, choice: str, state: np.ndarray) -> np.ndarray:
    """The route ``(P, 2)`` the human takes for ``choice`` from joint state ``(2, 4)``."""
    name = maneuver(sc, choice).route
    if name != "clear":
        return sc.route("human", name or None)
    return _clearest(sc, state)


def _clearest(sc: Scenario, state: np.ndarray) -> np.ndarray:
    """The human route that passes farthest from where the robot is heading: the free side."""
    robot = _heading_to(sc, state)
    routes = [sc.route("human", n) for n in sc.routes["human"]]
    return max(routes, key=lambda r: _distance_to(r, robot))


def _heading_to(sc: Scenario, state: np.ndarray) -> np.ndarray:
    """Where the robot will be in ``CLEAR_LOOKAHEAD_S`` at its current velocity, (2,)."""
    return state[ROBOT, :2] + CLEAR_LOOKAHEAD_S * dynamics.velocity(state[ROBOT], sc.robot)


def _distance_to(route: np.ndarray, point: np.ndarray) -> float:
    """Distance from ``point`` (2,) to the polyline ``route`` (P, 2)."""
    a, b = route[:-1], route[1:]
    ab = b - a
    t = np.clip(((point - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return float(norm2(a + t[:, None] * ab - point).min())


class Nominal:
    """The human on its own, as the clip shows it: its nominal route at its cruise speed
    (the scenario's nominal speed, else its speed at ``start`` ``(2, 4)``). A policy for
    ``server.sim.episode``."""

    def __init__(self, sc: Scenario, start: np.ndarray) -> None:
        nominal = sc.nominal.get("human")
        self.sc = sc
        self.route = sc.route("human", nominal.route if nominal else None)
        if nominal is not None and nominal.speed is not None:
            self.cruise = nominal.speed
        elif sc.human.kind == "car":
            self.cruise = float(start[HUMAN, 3])
        else:
            self.cruise = float(np.hypot(*start[HUMAN, 2:]))

    def act(self, states: np.ndarray, t: int, plans: object) -> np.ndarray:
        return controllers.follow_route(states[:, HUMAN], self.route, self.cruise, self.sc.human)


class ScriptedHuman:
    """The human car carrying out one choice from the moment it is made (joint state (2, 4)).

    As a policy for ``server.sim.episode`` (one world), it acts from step ``chosen_at``.
    """

    def __init__(self, sc: Scenario, choice: str, state: np.ndarray, chosen_at: int = 0) -> None:
        self.sc, self.maneuver = sc, maneuver(sc, choice)
        self.chosen_at = chosen_at
        self.route = human_route(sc, choice, state)
        self.robot_route = self.exit_s = None
        if sc.conflict is not None and sc.first_rule == "zone" and "robot" in sc.nominal:
            self.robot_route = sc.route("robot", sc.nominal["robot"].route)
            span = controllers.zone_span(self.robot_route, sc.conflict)
            self.exit_s = None if span is None else span[1]

    def robot_has_cleared(self, robot: np.ndarray) -> bool:
        """Whether the robot has driven past the conflict zone (its rear out of it)."""
        if self.exit_s is None or self.robot_route is None:
            return False
        along = float(controllers.project(robot[None, :2], self.robot_route)[0])
        return along > self.exit_s + self.sc.robot.length / 2

    def act(self, states: np.ndarray, t: int, plans: object) -> np.ndarray:
        return self.control(states[0], (t - self.chosen_at) * self.sc.dt)[None]

    def control(self, state: np.ndarray, waited_s: float) -> np.ndarray:
        """The control ``(2,)`` at joint state ``(2, 4)``, ``waited_s`` after choosing."""
        target = self.target_speed(state, waited_s, self.robot_has_cleared(state[ROBOT]))
        u = controllers.follow_route(state[None, HUMAN], self.route, target, self.sc.human)[0]
        return _emergency(self.sc, state, u)

    def target_speed(self, state: np.ndarray, waited_s: float, cleared: bool) -> float:
        """The speed the car makes for at joint state ``(2, 4)``; ``cleared``: whether the
        robot has driven past the conflict zone (``robot_has_cleared``)."""
        m = self.maneuver
        target = m.speed
        if m.then_speed is not None and (
            cleared or (m.patience_s is not None and waited_s >= m.patience_s)
        ):
            target = m.then_speed
        if m.follow_gap_s is not None:
            target = min(target, _following_speed(self.sc, state, m.follow_gap_s))
        return target


class ScriptedHumans:
    """``B`` scripted humans, world ``b`` driven by ``humans[b]``, acting as one batch.

    Each world's control is exactly its own ``ScriptedHuman``'s: the route following,
    which is elementwise along the batch, runs once per route for every world on it,
    the decisions around it world by world.
    """

    def __init__(self, humans: list[ScriptedHuman]) -> None:
        self.humans = humans
        self.sc = humans[0].sc
        by_route: dict[bytes, list[int]] = {}
        for b, h in enumerate(humans):
            by_route.setdefault(np.asarray(h.route).tobytes(), []).append(b)
        self._routes = [(humans[rows[0]].route, np.array(rows)) for rows in by_route.values()]
        # Whether the robot has cleared the zone is one projection for every world when
        # they watch one robot route past one exit (a scenario's humans all do).
        first = humans[0]
        self._shared_exit = (
            first.robot_route is not None
            and first.exit_s is not None
            and all(
                np.array_equal(h.robot_route, first.robot_route) and h.exit_s == first.exit_s
                for h in humans
            )
        )

    def _cleared(self, states: np.ndarray) -> list[bool]:
        """``robot_has_cleared`` of each world's robot, states ``(B, 2, 4)``."""
        if not self._shared_exit:
            return [h.robot_has_cleared(s[ROBOT]) for h, s in zip(self.humans, states, strict=True)]
        h = self.humans[0]
        assert h.robot_route is not None and h.exit_s is not None
        along = controllers.project(states[:, ROBOT, :2], h.robot_route)
        return (along > h.exit_s + self.sc.robot.length / 2).tolist()

    def act(self, states: np.ndarray, t: int, plans: object) -> np.ndarray:
        sc = self.sc
        cleared = self._cleared(states)
        targets = np.array([
            h.target_speed(s, (t - h.chosen_at) * sc.dt, c)
            for h, s, c in zip(self.humans, states, cleared, strict=True)
        ])  # fmt: skip
        u = np.empty((len(states), 2))
        for route, rows in self._routes:
            u[rows] = controllers.follow_route(states[rows, HUMAN], route, targets[rows], sc.human)
        return _emergencies(sc, states, u)


def _following_speed(sc: Scenario, state: np.ndarray, gap_s: float) -> float:
    """The speed that keeps ``gap_s`` seconds behind the robot when it is ahead in the path."""
    robot, human = state[ROBOT], state[HUMAN]
    v_h = dynamics.velocity(human, sc.human)
    speed_h = float(np.hypot(*v_h))
    forward = v_h / speed_h if speed_h > 1e-6 else np.asarray(sc.progress_axis, dtype=float)
    offset = robot[:2] - human[:2]
    ahead = float(offset @ forward)
    across = abs(float(offset[0] * forward[1] - offset[1] * forward[0]))
    if ahead <= 0 or across > (sc.robot.width + sc.human.width) / 2 + EMERGENCY_MARGIN:
        return np.inf
    bumper_gap = ahead - (sc.robot.length + sc.human.length) / 2
    robot_speed = float(dynamics.velocity(robot, sc.robot) @ forward)
    wanted = FOLLOW_MIN_GAP + gap_s * speed_h
    return max(0.0, robot_speed + FOLLOW_GAIN * (bumper_gap - wanted))


def _out_of_reach(sc: Scenario, state: np.ndarray) -> bool:
    """Whether the two are too far apart to touch within ``EMERGENCY_HORIZON_S`` whatever
    either does: their grown bodies' half-diagonals plus the most both can cover (so
    skipping the test then changes nothing)."""
    return float(norm2(state[ROBOT, :2] - state[HUMAN, :2])) > _reach(sc)


def _reach(sc: Scenario) -> float:
    """The centre distance beyond which ``_out_of_reach``."""
    return _emergency_table(sc.robot, sc.human)[0]


def _emergencies(sc: Scenario, states: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``_emergency`` of ``B`` worlds, states ``(B, 2, 4)`` and controls ``(B, 2)``: cars
    compiled (``kernels``), bit for bit ``_emergency``."""
    r, h = sc.robot, sc.human
    if not (r.kind == h.kind == "car" and kernels.compiled()):
        return np.stack([_emergency(sc, s, u[b]) for b, s in enumerate(states)])
    reach, within, robot, human = _emergency_table(r, h)
    return kernels.car_emergencies(
        np.ascontiguousarray(states, dtype=float), np.ascontiguousarray(u, dtype=float),
        reach, within, EMERGENCY_MARGIN, EMERGENCY_HORIZON_S, EMERGENCY_STEPS, robot, human,
    )  # fmt: skip


@functools.lru_cache(maxsize=64)
def _emergency_table(r: AgentSpec, h: AgentSpec) -> tuple[float, float, np.ndarray, np.ndarray]:
    """What ``kernels.car_emergencies`` needs of a pair of bodies, made once per pair: it
    is asked for every step of every world."""
    reach = sum(
        0.5 * float(np.hypot(a.length + 2 * EMERGENCY_MARGIN, a.width + 2 * EMERGENCY_MARGIN))
        + (a.max_speed + a.max_accel * EMERGENCY_HORIZON_S) * EMERGENCY_HORIZON_S
        for a in (r, h)
    )
    robot, human = (np.array([a.length, a.width, a.max_speed, a.min_accel, a.max_accel])
                    for a in (r, h))  # fmt: skip
    # Writeable, though shared by every call and never written: numba compiles read-only
    # arrays as a type of their own, which the warm-up does not cover.
    return reach, world._within(r, h, EMERGENCY_MARGIN), robot, human


def _emergency(sc: Scenario, state: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``u``, unless the cars would touch within a second: then brake, or go on at full
    throttle if only that avoids the contact."""
    if _out_of_reach(sc, state):
        return u
    robot = _extrapolate(sc.robot, state[ROBOT], 0.0)

    def touches(accel: float) -> bool:
        human = _extrapolate(sc.human, state[HUMAN], accel)
        return bool(world.collide(sc, robot, human, inflate=EMERGENCY_MARGIN).any())

    if not touches(0.0):
        return u
    if touches(-_decel(sc)) and not touches(sc.human.max_accel):
        return _full_ahead(sc, u)
    return _braking(sc, state[HUMAN])


def _decel(sc: Scenario) -> float:
    spec = sc.human
    return -spec.min_accel if spec.kind == "car" else spec.max_accel


def _extrapolate(spec: AgentSpec, state: np.ndarray, accel: float) -> np.ndarray:
    """States ``(10, 4)`` over the next second of an agent going straight on at ``accel``."""
    velocity = dynamics.velocity(state, spec)
    speed = float(np.hypot(*velocity))
    heading = float(dynamics.heading(state, spec))
    direction = velocity / speed if speed > 1e-9 else np.array([np.cos(heading), np.sin(heading)])
    dt = EMERGENCY_HORIZON_S / EMERGENCY_STEPS
    v = np.clip(speed + accel * dt * np.arange(EMERGENCY_STEPS + 1), 0.0, spec.max_speed)
    dist = np.cumsum(0.5 * (v[:-1] + v[1:]) * dt)
    out = np.repeat(state[None], EMERGENCY_STEPS, axis=0)
    out[:, :2] = state[:2] + dist[:, None] * direction
    if spec.kind == "car":
        out[:, 3] = v[1:]
    else:
        out[:, 2:] = v[1:, None] * direction
    return out


def _braking(sc: Scenario, human: np.ndarray) -> np.ndarray:
    spec = sc.human
    if spec.kind == "car":
        return np.array([0.0, spec.min_accel])
    v = human[2:]
    speed = np.hypot(*v)
    return -v / max(speed, 1e-9) * spec.max_accel if speed > 1e-9 else np.zeros(2)


def _full_ahead(sc: Scenario, u: np.ndarray) -> np.ndarray:
    spec = sc.human
    if spec.kind == "car":
        return np.array([u[0], spec.max_accel])
    norm = float(np.hypot(*u))
    return u / norm * spec.max_accel if norm > 1e-9 else u
