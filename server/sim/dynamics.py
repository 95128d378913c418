"""Batched agent dynamics: the kinematic bicycle (cars) and a 2-D point mass.

Every function takes arrays with arbitrary leading batch axes ``...`` and is
elementwise over them, so a batch of N worlds gives bit-for-bit the numbers of
N single runs (no reductions or BLAS calls across the batch).
"""

from __future__ import annotations

import functools

import numpy as np

from server.sim import kernels
from server.sim.agents import AgentSpec
from server.sim.fastmath import clip, norm2, sincos


def clip_controls(control: np.ndarray, spec: AgentSpec) -> np.ndarray:
    """Clip controls ``(..., 2)`` to the agent's bounds.

    Cars: steering to ``[-max_steer, max_steer]``, acceleration to
    ``[min_accel, max_accel]``. Point masses: the acceleration vector is
    scaled down to norm ``max_accel``.
    """
    control = np.asarray(control, dtype=float)
    if spec.kind == "car":
        steer = clip(control[..., 0], -spec.max_steer, spec.max_steer)
        accel = clip(control[..., 1], spec.min_accel, spec.max_accel)
        return np.stack([steer, accel], axis=-1)
    return _clip_norm(control, spec.max_accel)


def _clip_norm(vec: np.ndarray, limit: float) -> np.ndarray:
    norm = norm2(vec)
    scale = np.where(norm > limit, limit / np.maximum(norm, 1e-300), 1.0)
    return vec * scale[..., None]


def bicycle_step(
    state: np.ndarray,
    control: np.ndarray,
    dt: float,
    spec: AgentSpec,
    speed_bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """One step of the kinematic bicycle model (CARLO's, centre of mass mid-body).

    Parameters
    ----------
    state : (..., 4) array of ``(x, y, heading, speed)``.
    control : (..., 2) array of ``(steering angle, acceleration)``; clipped.
    dt : step length in seconds.
    speed_bounds : per-state ``(min, max)`` speeds ``(...)`` instead of the spec's, so that
        cars of one body but different speed limits step in one call (each within
        ``spec``'s range).

    Returns
    -------
    (..., 4) next state.

    The slip angle is ``beta = atan(tan(steer) * lr / (lf + lr))`` with
    ``lf = lr = length / 2``. Speed changes linearly and is clipped to the
    agent's bounds; over the step the centre moves along the exact circular
    arc for the step's mean speed, so constant-speed motion (a straight line
    or a constant-steer circle) is integrated without error, and so is the
    distance covered under constant acceleration.
    """
    state = np.asarray(state, dtype=float)
    control = np.asarray(control, dtype=float)
    x, y, heading, speed = state[..., 0], state[..., 1], state[..., 2], state[..., 3]
    steer = clip(control[..., 0], -spec.max_steer, spec.max_steer)
    accel = clip(control[..., 1], spec.min_accel, spec.max_accel)
    lr = spec.length / 2.0
    tan_beta = 0.5 * np.tan(steer)
    beta = np.arctan(tan_beta)
    sin_beta = tan_beta / np.sqrt(1.0 + tan_beta * tan_beta)
    lo, hi = (spec.min_speed, spec.max_speed) if speed_bounds is None else speed_bounds
    new_speed = clip(speed + accel * dt, lo, hi)
    dist = (speed + new_speed) * (0.5 * dt)
    dpsi = dist * sin_beta * (1.0 / lr)
    half = 0.5 * dpsi
    # The arc's chord: length dist * sin(half) / half, direction heading + beta + half.
    chord = dist * _sin_over_x(half, small=_max_half_turn(spec, dt) < SMALL_TURN)
    sin_m, cos_m = sincos(heading + beta + half)
    out = np.empty((*np.broadcast_shapes(state.shape[:-1], control.shape[:-1]), 4))
    out[..., 0] = x + chord * cos_m
    out[..., 1] = y + chord * sin_m
    out[..., 2] = heading + dpsi
    out[..., 3] = new_speed
    return out


SMALL_TURN = 0.1
"""Below this half-angle (rad) the Taylor polynomial of sin(x)/x is exact in float64."""


@functools.lru_cache(maxsize=64)
def _max_half_turn(spec: AgentSpec, dt: float) -> float:
    """Largest half heading change of one step that the car's bounds allow."""
    tan_beta = 0.5 * np.tan(spec.max_steer)
    sin_beta = tan_beta / np.sqrt(1.0 + tan_beta * tan_beta)
    top = max(abs(spec.min_speed), abs(spec.max_speed))
    return float(0.5 * top * dt * sin_beta / (spec.length / 2.0))


def _sin_over_x(x: np.ndarray, small: bool = False) -> np.ndarray:
    """``sin(x) / x`` elementwise (1 at 0).

    The Taylor polynomial through x**8 is exact to double precision for
    |x| < SMALL_TURN; ``small=True`` promises every argument is that small
    (the car's bounds guarantee it), otherwise larger ones take the sine.
    """
    x2 = x * x
    out = 1.0 - x2 * (1 / 6 - x2 * (1 / 120 - x2 * (1 / 5040 - x2 * (1 / 362880))))
    if not small:
        big = np.abs(x) >= SMALL_TURN
        if np.any(big):
            out = np.where(big, np.sin(x) / np.where(big, x, 1.0), out)
    return out


def point_mass_step(
    state: np.ndarray, control: np.ndarray, dt: float, spec: AgentSpec
) -> np.ndarray:
    """One step of a 2-D point mass.

    Parameters
    ----------
    state : (..., 4) array of ``(x, y, vx, vy)``.
    control : (..., 2) acceleration ``(ax, ay)``; its norm is clipped to ``max_accel``.

    Returns
    -------
    (..., 4) next state. The velocity norm is clipped to ``max_speed``; the
    position advances by the mean of the old and new velocity, exact under
    constant, unclipped acceleration.
    """
    state = np.asarray(state, dtype=float)
    pos, vel = state[..., :2], state[..., 2:]
    new_vel = _clip_norm(vel + clip_controls(control, spec) * dt, spec.max_speed)
    return np.concatenate([pos + 0.5 * (vel + new_vel) * dt, new_vel], axis=-1)


def step(state: np.ndarray, control: np.ndarray, dt: float, spec: AgentSpec) -> np.ndarray:
    """Advance one agent's ``(..., 4)`` state by one step under ``(..., 2)`` controls.

    A car's step is a one-step ``rollout`` (compiled), bit for bit ``bicycle_step``."""
    if spec.kind != "car":
        return point_mass_step(state, control, dt, spec)
    if not kernels.compiled():
        return bicycle_step(state, control, dt, spec)
    state = np.asarray(state, dtype=float)
    control = np.asarray(control, dtype=float)
    return rollout(state, control[..., None, :], dt, spec)[..., 1, :]


def rollout(state: np.ndarray, controls: np.ndarray, dt: float, spec: AgentSpec) -> np.ndarray:
    """Open-loop rollout of one agent, vectorised over the batch and over time.

    Parameters
    ----------
    state : (..., 4) start states.
    controls : (..., T, 2) control sequences (broadcast against ``state``).

    Returns
    -------
    (..., T + 1, 4) states, index 0 being the start state.

    Only the clipped speed (or velocity) recursion runs step by step; heading
    and position are cumulative sums of per-step increments, which numpy adds
    in the same order as repeated :func:`step` calls, so the two agree bit
    for bit.
    """
    state = np.asarray(state, dtype=float)
    controls = np.asarray(controls, dtype=float)
    batch = state.shape[:-1]
    if batch != controls.shape[:-2]:  # (a planner's calls mostly match: no broadcasting)
        batch = np.broadcast_shapes(batch, controls.shape[:-2])
        if state.shape[:-1] != batch:
            state = np.broadcast_to(state, (*batch, 4))
        if controls.shape[:-2] != batch:
            controls = np.broadcast_to(controls, (*batch, *controls.shape[-2:]))
    horizon = controls.shape[-2]
    if not kernels.compiled():
        if spec.kind != "car":
            return _point_mass_rollout(state, controls, dt, spec)
        return bicycle_rollout_reference(state, controls, dt, spec)
    # Compiled (``kernels``), bit for bit the references.
    if spec.kind != "car":
        out = kernels.point_mass_rollouts(
            np.ascontiguousarray(state).reshape(-1, 4),
            np.ascontiguousarray(controls).reshape(-1, horizon, 2),
            dt, spec.max_accel, spec.max_speed,
        )  # fmt: skip
        return out.reshape(*batch, horizon + 1, 4)
    out = kernels.bicycle_rollouts(
        np.ascontiguousarray(state).reshape(-1, 4),
        np.ascontiguousarray(controls).reshape(-1, horizon, 2),
        dt, spec.length, spec.max_steer, spec.min_accel, spec.max_accel,
        spec.min_speed, spec.max_speed, _max_half_turn(spec, dt) < SMALL_TURN,
    )  # fmt: skip
    return out.reshape(*batch, horizon + 1, 4)


def bicycle_rollout_reference(
    state: np.ndarray, controls: np.ndarray, dt: float, spec: AgentSpec
) -> np.ndarray:
    horizon = controls.shape[-2]
    steer = clip(controls[..., 0], -spec.max_steer, spec.max_steer)  # (..., T)
    accel = clip(controls[..., 1], spec.min_accel, spec.max_accel)
    speed = np.empty((*state.shape[:-1], horizon + 1))
    speed[..., 0] = state[..., 3]
    dv = accel * dt
    for t in range(horizon):  # the one sequential part: a clipped running sum
        speed[..., t + 1] = clip(speed[..., t] + dv[..., t], spec.min_speed, spec.max_speed)
    lr = spec.length / 2.0
    tan_beta = 0.5 * np.tan(steer)
    beta = np.arctan(tan_beta)
    sin_beta = tan_beta / np.sqrt(1.0 + tan_beta * tan_beta)
    dist = (speed[..., :-1] + speed[..., 1:]) * (0.5 * dt)
    dpsi = dist * sin_beta * (1.0 / lr)
    half = 0.5 * dpsi
    chord = dist * _sin_over_x(half, small=_max_half_turn(spec, dt) < SMALL_TURN)
    out = np.empty((*state.shape[:-1], horizon + 1, 4))
    out[..., 3] = speed
    out[..., 2] = np.cumsum(np.concatenate([state[..., 2:3], dpsi], axis=-1), axis=-1)
    sin_m, cos_m = sincos(out[..., :-1, 2] + beta + half)
    out[..., 0] = np.cumsum(np.concatenate([state[..., 0:1], chord * cos_m], axis=-1), axis=-1)
    out[..., 1] = np.cumsum(np.concatenate([state[..., 1:2], chord * sin_m], axis=-1), axis=-1)
    return out


def _point_mass_rollout(
    state: np.ndarray, controls: np.ndarray, dt: float, spec: AgentSpec
) -> np.ndarray:
    horizon = controls.shape[-2]
    dv = clip_controls(controls, spec) * dt  # (..., T, 2)
    vel = np.empty((*state.shape[:-1], horizon + 1, 2))
    vel[..., 0, :] = state[..., 2:]
    for t in range(horizon):  # the one sequential part: a norm-clipped running sum
        vel[..., t + 1, :] = _clip_norm(vel[..., t, :] + dv[..., t, :], spec.max_speed)
    step_pos = 0.5 * (vel[..., :-1, :] + vel[..., 1:, :]) * dt
    out = np.empty((*state.shape[:-1], horizon + 1, 4))
    out[..., :2] = np.cumsum(np.concatenate([state[..., None, :2], step_pos], axis=-2), axis=-2)
    out[..., 2:] = vel
    return out


def velocity(state: np.ndarray, spec: AgentSpec) -> np.ndarray:
    """World-frame velocity ``(..., 2)`` of ``(..., 4)`` states."""
    state = np.asarray(state, dtype=float)
    if spec.kind == "car":
        sin_h, cos_h = sincos(state[..., 2])
        return state[..., 3:4] * np.stack([cos_h, sin_h], axis=-1)
    return state[..., 2:4]


def heading(state: np.ndarray, spec: AgentSpec) -> np.ndarray:
    """Body heading ``(...)``: a car's yaw, a point mass's direction of motion."""
    state = np.asarray(state, dtype=float)
    if spec.kind == "car":
        return state[..., 2]
    return np.arctan2(state[..., 3], state[..., 2])
