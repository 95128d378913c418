"""The joint world of one robot and one human: stepping, contact and rewards.

A world state is ``(..., 2, 4)`` (agent ``ROBOT`` then ``HUMAN``); every
function here is vectorised over the leading axes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from server.sim import dynamics, geometry, kernels, rewards
from server.sim.agents import HUMAN, ROBOT, AgentSpec
from server.sim.scenarios.base import Scenario


def step_worlds(scenario: Scenario, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Advance worlds ``(..., 2, 4)`` by one step under controls ``(..., 2, 2)``
    (two cars compiled, bit for bit ``dynamics.step`` of each)."""
    r, h = scenario.robot, scenario.human
    if r.kind == h.kind == "car" and kernels.compiled():
        states = np.asarray(states, dtype=float)
        controls = np.broadcast_to(np.asarray(controls, dtype=float), (*states.shape[:-1], 2))
        specs, small = _car_table(r, h, scenario.dt)
        out = kernels.car_world_steps(
            np.ascontiguousarray(states).reshape(-1, 2, 4),
            np.ascontiguousarray(controls).reshape(-1, 2, 2), scenario.dt, specs, small,
        )  # fmt: skip
        return out.reshape(states.shape)
    robot = dynamics.step(
        states[..., ROBOT, :], controls[..., ROBOT, :], scenario.dt, scenario.robot
    )
    human = dynamics.step(
        states[..., HUMAN, :], controls[..., HUMAN, :], scenario.dt, scenario.human
    )
    return np.stack([robot, human], axis=-2)


@functools.lru_cache(maxsize=64)
def _car_table(r: AgentSpec, h: AgentSpec, dt: float) -> tuple[np.ndarray, np.ndarray]:
    specs = np.array([[a.length, a.max_steer, a.min_accel, a.max_accel, a.min_speed,
                       a.max_speed] for a in (r, h)])  # fmt: skip
    small = np.array([dynamics._max_half_turn(a, dt) < dynamics.SMALL_TURN for a in (r, h)])
    return specs, small


def collide(
    scenario: Scenario, robot: np.ndarray, human: np.ndarray, inflate: float = 0.0
) -> np.ndarray:
    """Whether the two bodies overlap, ``(...)`` bool, for robot/human states ``(..., 4)``.

    Cars are oriented rectangles (exact separating-axis test); point masses
    are discs. ``inflate`` grows every body by that many metres on each side
    (planners use it as a safety margin; outcomes and scores never do).
    """
    r, h = scenario.robot, scenario.human
    if inflate == 0.0 and r.kind == "car" and h.kind == "car":
        return geometry.boxes_overlap(
            robot[..., :2], robot[..., 2], r.length, r.width,
            human[..., :2], human[..., 2], h.length, h.width,
        )  # fmt: skip
    return separation(scenario, robot, human, reach=inflate if inflate > 0 else None) < inflate


def centre_distance(robot: np.ndarray, human: np.ndarray) -> np.ndarray:
    """Distance between the agents' centres, ``(...)``, for states ``(..., 4)`` (broadcast).

    Written in place: at a planner's sizes the temporaries cost more than the arithmetic.
    """
    gx = np.subtract(human[..., 0], robot[..., 0])
    gy = np.subtract(human[..., 1], robot[..., 1])
    gx *= gx
    gy *= gy
    gx += gy
    return np.sqrt(gx, out=gx)


def separation(
    scenario: Scenario,
    robot: np.ndarray,
    human: np.ndarray,
    reach: float | None = None,
    centre: np.ndarray | None = None,
) -> np.ndarray:
    """How far both bodies may grow on every side before they touch, ``(...)``.

    Negative when they overlap; ``collide(..., inflate=g)`` is ``separation < g``.
    For cars see :func:`geometry.box_separation`; for discs it is half the gap.

    With ``reach``, car pairs too far apart for bodies grown by ``reach`` to touch
    get ``reach`` itself, a lower bound, so every test ``separation < g`` with
    ``g <= reach`` is exact while the separating-axis work is done only for pairs
    within reach: a body grown by g lies inside its circumscribed circle grown
    by g * sqrt(2), so bodies whose centres are farther apart than the two
    radii plus 2 sqrt(2) g cannot touch. ``centre`` is ``centre_distance`` when the
    caller has it already.
    """
    r, h = scenario.robot, scenario.human
    if r.kind == "car" and h.kind == "car":
        if reach is None or robot.ndim == human.ndim == 1:  # one pair: nothing to skip
            return geometry.box_separation(
                robot[..., :2], robot[..., 2], r.length, r.width,
                human[..., :2], human[..., 2], h.length, h.width,
            )  # fmt: skip
        if centre is None:
            centre = centre_distance(robot, human)
        return _separation_within(r, h, robot, human, reach, centre)
    if r.kind == "point" and h.kind == "point":
        return 0.5 * geometry.disc_distance(robot[..., :2], r.radius, human[..., :2], h.radius)
    raise NotImplementedError("contact between a car and a point mass is not modelled")


def distance(scenario: Scenario, robot: np.ndarray, human: np.ndarray) -> np.ndarray:
    """Gap ``(...)`` between the two bodies (0 for overlapping cars, negative for discs)."""
    r, h = scenario.robot, scenario.human
    if r.kind == "car" and h.kind == "car":
        return geometry.box_distance(
            robot[..., :2], robot[..., 2], r.length, r.width,
            human[..., :2], human[..., 2], h.length, h.width,
        )  # fmt: skip
    if r.kind == "point" and h.kind == "point":
        return geometry.disc_distance(robot[..., :2], r.radius, human[..., :2], h.radius)
    raise NotImplementedError("contact between a car and a point mass is not modelled")


def on_road(scenario: Scenario, agent_states: np.ndarray) -> np.ndarray:
    """Whether an agent's centre lies in the drivable region, ``(...)`` bool."""
    return geometry.inside_any(agent_states[..., :2], scenario.drivable)


@dataclass(frozen=True)
class StepEvaluation:
    """Contact and rewards of states, all shaped like the states' batch axes ``(...)``."""

    collision: np.ndarray
    human_on_road: np.ndarray
    robot_reward: np.ndarray
    human_reward: np.ndarray


def evaluate(
    scenario: Scenario,
    robot: np.ndarray,
    human: np.ndarray,
    inflate: float = 0.0,
    collision: np.ndarray | None = None,
) -> StepEvaluation:
    """Exact collision, on-road flag and both rewards for robot/human states ``(..., 4)``.

    Robot and human batch axes broadcast, so ``robot[:, None]`` against
    ``human[None, :]`` scores every robot-human pair. ``inflate`` is the
    planners' safety margin (see :func:`collide`); it is 0 for anything scored.
    A caller that already knows the contact flags passes them as ``collision``.
    """
    if collision is None:
        collision = collide(scenario, robot, human, inflate)
    human_on_road = on_road(scenario, human)
    if scenario.reward == "driving":
        r_r, r_h = rewards.driving_rewards(human[..., 3], collision, ~human_on_road)
    else:
        r_fwd = _along(dynamics.velocity(robot, scenario.robot), scenario.robot_forward)
        h_fwd = _along(dynamics.velocity(human, scenario.human), scenario.progress_axis)
        r_r, r_h = rewards.drone_rewards(r_fwd, h_fwd, collision)
    return StepEvaluation(collision, human_on_road, r_r, r_h)


def _along(vectors: np.ndarray, axis: tuple[float, float]) -> np.ndarray:
    """Component ``(...)`` of ``(..., 2)`` vectors along ``axis``.

    Written out rather than ``@`` so no BLAS kernel (whose blocking depends
    on the batch size) touches the numbers.
    """
    return vectors[..., 0] * axis[0] + vectors[..., 1] * axis[1]


def _separation_within(
    r: AgentSpec,
    h: AgentSpec,
    robot: np.ndarray,
    human: np.ndarray,
    reach: float,
    centre: np.ndarray,
) -> np.ndarray:
    """``separation`` exact for car pairs within ``reach``, ``reach`` for the rest."""
    near = centre <= _within(r, h, reach)
    out = np.full(centre.shape, float(reach))
    if near.any():
        idx = np.nonzero(near)
        rb, hb = _gather(robot, idx), _gather(human, idx)
        out[idx] = geometry.box_separation(
            rb[:, :2], rb[:, 2], r.length, r.width, hb[:, :2], hb[:, 2], h.length, h.width
        )
    return out


def _within(r: AgentSpec, h: AgentSpec, reach: float) -> float:
    """The centre distance beyond which bodies grown by ``reach`` cannot touch."""
    far = 0.5 * (np.hypot(r.length, r.width) + np.hypot(h.length, h.width))
    far += 2.0 * np.sqrt(2.0) * reach
    # A hair beyond the bound, so rounding never leaves out a pair that can touch.
    return float(far * (1.0 + 1e-9))


def car_pairs(
    scenario: Scenario, robot: np.ndarray, human: np.ndarray, reach: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """Centre distance and ``separation`` (with ``reach``) of every pair of robot
    ``(..., K, T, 4)`` and human ``(..., M, T, 4)`` car trajectories with the same leading
    axes ``...``: both ``(..., K, M, T)``, compiled, bit for bit what
    ``centre_distance`` and ``separation`` give broadcast."""
    r, h = scenario.robot, scenario.human
    lead = robot.shape[:-3]
    k, t = robot.shape[-3], robot.shape[-2]
    m = human.shape[-3]
    centre, sep = kernels.car_pairs(
        np.ascontiguousarray(robot, dtype=float).reshape(-1, k, t, 4),
        np.ascontiguousarray(human, dtype=float).reshape(-1, m, t, 4),
        r.length, r.width, h.length, h.width,
        np.inf if reach is None else float(reach),
        np.inf if reach is None else _within(r, h, reach),
    )  # fmt: skip
    return centre.reshape(*lead, k, m, t), sep.reshape(*lead, k, m, t)


def _gather(states: np.ndarray, idx: tuple[np.ndarray, ...]) -> np.ndarray:
    """``(N, 4)`` states at ``idx``, indices into the broadcast of ``states``'s batch axes
    (a size-1 axis is index 0 throughout, as broadcasting reads it)."""
    own = states.shape[:-1]
    axes = idx[len(idx) - len(own) :]
    picked = states[tuple(i if n > 1 else 0 for i, n in zip(axes, own, strict=True))]
    # One state for every pair (no batch axis, or only size-1 ones): (4,) -> (N, 4).
    return np.broadcast_to(picked, (len(idx[0]), states.shape[-1])) if picked.ndim == 1 else picked
