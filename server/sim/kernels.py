"""Compiled kernels for the loops numpy cannot vectorise: closed-loop route tracking.

Tracking a route is sequential in time (each step's look-ahead point depends on
where the last step ended), so in numpy every step of every plan is a dozen
calls on arrays of a few dozen rows, and the call overhead, not the
arithmetic, is what a trial costs (about a third of a trial's CPU was spent in
``tracking.track``). Here the same loop runs compiled, element by element.

Each kernel performs the numpy code's floating-point operations in the same
order, and calls the same C library for ``tan`` and ``arctan``, so its results
are the numpy reference's bit for bit (``tests/test_kernels.py`` checks each
kernel against the numpy it replaces, which stays as the reference); stored
trials replay unchanged. Numba compiles on first use and caches the machine
code beside this file.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator

import numpy as np
from numba import njit

_compiled = os.environ.get("INFLUENCE_KERNELS", "compiled") != "numpy"


def compiled() -> bool:
    """Whether the hot loops run compiled (the default) or as the numpy reference
    (``INFLUENCE_KERNELS=numpy``: the code path before the kernels, which ``bench``
    keeps as its baseline). Both give the same numbers."""
    return _compiled


@contextlib.contextmanager
def numpy_reference() -> Iterator[None]:
    """Run the numpy reference instead of the kernels in this process, for a while.

    It flips one flag of the process, not of a thread: every thread runs the reference
    meanwhile, and two threads that nest it must leave in the order they entered. The
    benches and tests that use it run one simulation at a time.
    """
    global _compiled
    before, _compiled = _compiled, False
    try:
        yield
    finally:
        _compiled = before


# sin(x) / x's Taylor coefficients, as ``dynamics._sin_over_x`` writes them.
_C3, _C5, _C7, _C9 = 1 / 6, 1 / 120, 1 / 5040, 1 / 362880


@njit(cache=True, nogil=True)
def _clip(x: float, lo: float, hi: float) -> float:
    # np.minimum(np.maximum(x, lo), hi) for numbers that are not NaN.
    y = x if x >= lo else lo
    return y if y <= hi else hi


@njit(cache=True, nogil=True)
def _sin_over_x(x: float, small: bool) -> float:
    x2 = x * x
    out = 1.0 - x2 * (_C3 - x2 * (_C5 - x2 * (_C7 - x2 * _C9)))
    if not small and abs(x) >= 0.1:
        out = math.sin(x) / x
    return out


@njit(cache=True, nogil=True)
def _sincos(x: float) -> tuple[float, float]:
    # fastmath.sincos: the half-angle tangent.
    t = math.tan(0.5 * x)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return 2.0 * t * inv, (1.0 - t2) * inv


@njit(cache=True, nogil=True)
def _bicycle(
    x: float, y: float, psi: float, v: float, u0: float, u1: float, dt: float,
    inv_lr: float, max_steer: float, min_accel: float, max_accel: float,
    lo: float, hi: float, small: bool,
) -> tuple[float, float, float, float]:  # fmt: skip
    """``dynamics.bicycle_step`` of one car: the state after one step under ``(u0, u1)``."""
    steer = _clip(u0, -max_steer, max_steer)
    accel = _clip(u1, min_accel, max_accel)
    tan_beta = 0.5 * math.tan(steer)
    beta = math.atan(tan_beta)
    sin_beta = tan_beta / math.sqrt(1.0 + tan_beta * tan_beta)
    new_v = _clip(v + accel * dt, lo, hi)
    step = (v + new_v) * (0.5 * dt)
    dpsi = step * sin_beta * inv_lr
    half = 0.5 * dpsi
    chord = step * _sin_over_x(half, small)
    sin_m, cos_m = _sincos(psi + beta + half)
    return x + chord * cos_m, y + chord * sin_m, psi + dpsi, new_v


@njit(cache=True, nogil=True)
def _nearest_sample(
    flat_x: np.ndarray, flat_y: np.ndarray, b: int, last: int, half_window: int,
    nearest: int, x: float, y: float,
) -> int:  # fmt: skip
    """``tracking._Selected.lookahead_points``'s search: every sample at first (``nearest``
    < 0), then a window around the last nearest sample."""
    best_d = np.inf
    if nearest < 0:
        for j in range(last + 1):
            gx, gy = flat_x[b + j] - x, flat_y[b + j] - y
            d = gx * gx + gy * gy
            if d < best_d:
                best_d, nearest = d, j
        return nearest
    best_o = 0
    for o in range(-half_window, half_window + 1):
        col = min(max(nearest + o, 0), last)
        gx, gy = flat_x[b + col] - x, flat_y[b + col] - y
        d = gx * gx + gy * gy
        if d < best_d:
            best_d, best_o = d, o
    return min(max(nearest + best_o, 0), last)


@njit(cache=True, nogil=True)
def _pursue_car(tx: float, ty: float, psi: float, v: float, v_goal: float, length: float,
                speed_gain: float) -> tuple[float, float]:  # fmt: skip
    """``controllers.pursue`` for one car, the target ``(tx, ty)`` from its centre: pure
    pursuit's steering angle and the proportional acceleration."""
    dist = math.sqrt(tx * tx + ty * ty)
    dist = dist if dist >= 1e-9 else 1e-9
    sin_h, cos_h = _sincos(psi)
    sin_alpha = (cos_h * ty - sin_h * tx) / dist
    sin_b = _clip(sin_alpha * length / dist, -1.0, 1.0)
    tan_b = sin_b / math.sqrt(1.0 - sin_b * sin_b + 1e-300)
    return math.atan(2.0 * tan_b), speed_gain * (v_goal - v)


@njit(cache=True, nogil=True)
def _box_separation(gx: float, gy: float, ha: float, hb: float, hla: float, hwa: float,
                    hlb: float, hwb: float) -> float:  # fmt: skip
    """``geometry.box_separation`` of two boxes (half sizes ``hla, hwa`` and ``hlb, hwb``,
    headings ``ha``, ``hb``), ``(gx, gy)`` from the first centre to the second."""
    sin_a, cos_a = _sincos(ha)
    sin_b, cos_b = _sincos(hb)
    c = abs(cos_b * cos_a + sin_b * sin_a)
    s = abs(sin_b * cos_a - cos_b * sin_a)
    m1 = abs(gx * cos_a + gy * sin_a) - (hla + hlb * c + hwb * s)
    m2 = abs(gy * cos_a - gx * sin_a) - (hwa + hlb * s + hwb * c)
    m3 = abs(gx * cos_b + gy * sin_b) - (hlb + hla * c + hwa * s)
    m4 = abs(gy * cos_b - gx * sin_b) - (hwb + hla * s + hwa * c)
    return max(max(m1, m2), max(m3, m4)) / (1.0 + c + s)


@njit(cache=True, nogil=True)
def track_cars(
    start: np.ndarray,
    flat_x: np.ndarray,
    flat_y: np.ndarray,
    base: np.ndarray,
    last: int,
    ahead: int,
    half_window: int,
    speeds: np.ndarray,
    dt: float,
    length: float,
    max_steer: float,
    min_accel: float,
    max_accel: float,
    lo: np.ndarray,
    hi: np.ndarray,
    small: bool,
    speed_gain: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``tracking.track`` for cars: pure pursuit of a sampled route, bicycle steps.

    start : (K, 4); base : (K,) each manoeuvre's route's first index into the flat
    tables ``flat_x``, ``flat_y``; ``last`` a route's last sample; ``ahead`` the
    look-ahead in samples; speeds : (K, H) target speeds; lo, hi : (K,) speed bounds.
    Returns controls (K, H, 2) and states (K, H + 1, 4).
    """
    k, horizon = speeds.shape
    controls = np.empty((k, horizon, 2))
    states = np.empty((k, horizon + 1, 4))
    inv_lr = 1.0 / (length / 2.0)
    for i in range(k):
        x, y, psi, v = start[i, 0], start[i, 1], start[i, 2], start[i, 3]
        states[i, 0, 0], states[i, 0, 1], states[i, 0, 2], states[i, 0, 3] = x, y, psi, v
        b = base[i]
        nearest = -1
        for t in range(horizon):
            nearest = _nearest_sample(flat_x, flat_y, b, last, half_window, nearest, x, y)
            j = min(nearest + ahead, last) + b
            u0, u1 = _pursue_car(flat_x[j] - x, flat_y[j] - y, psi, v, speeds[i, t], length,
                                 speed_gain)  # fmt: skip
            controls[i, t, 0], controls[i, t, 1] = u0, u1
            x, y, psi, v = _bicycle(x, y, psi, v, u0, u1, dt, inv_lr, max_steer, min_accel,
                                    max_accel, lo[i], hi[i], small)  # fmt: skip
            states[i, t + 1, 0], states[i, t + 1, 1] = x, y
            states[i, t + 1, 2], states[i, t + 1, 3] = psi, v
    return controls, states


@njit(cache=True, nogil=True)
def _point_mass(
    x: float, y: float, vx: float, vy: float, u0: float, u1: float, dt: float,
    max_accel: float, max_speed: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """One ``dynamics.point_mass_step``: the acceleration, then the velocity, norm-clipped;
    the position advanced by the mean of the two velocities."""
    norm = math.sqrt(u0 * u0 + u1 * u1)
    scale = max_accel / max(norm, 1e-300) if norm > max_accel else 1.0
    wx, wy = vx + u0 * scale * dt, vy + u1 * scale * dt
    norm = math.sqrt(wx * wx + wy * wy)
    scale = max_speed / max(norm, 1e-300) if norm > max_speed else 1.0
    nx, ny = wx * scale, wy * scale
    return x + 0.5 * (vx + nx) * dt, y + 0.5 * (vy + ny) * dt, nx, ny


@njit(cache=True, nogil=True)
def track_point_masses(
    start: np.ndarray,
    flat_x: np.ndarray,
    flat_y: np.ndarray,
    base: np.ndarray,
    last: int,
    ahead: int,
    half_window: int,
    speeds: np.ndarray,
    dt: float,
    max_accel: float,
    max_speed: float,
    speed_gain: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``tracking.track`` for point masses (``track_cars``' arguments, ``(x, y, vx, vy)``
    states): accelerate towards the look-ahead point at the target speed."""
    k, horizon = speeds.shape
    controls = np.empty((k, horizon, 2))
    states = np.empty((k, horizon + 1, 4))
    for i in range(k):
        x, y, vx, vy = start[i, 0], start[i, 1], start[i, 2], start[i, 3]
        states[i, 0, 0], states[i, 0, 1], states[i, 0, 2], states[i, 0, 3] = x, y, vx, vy
        b = base[i]
        nearest = -1
        for t in range(horizon):
            nearest = _nearest_sample(flat_x, flat_y, b, last, half_window, nearest, x, y)
            j = min(nearest + ahead, last) + b
            # controllers.pursue (point mass)
            tx, ty = flat_x[j] - x, flat_y[j] - y
            dist = math.sqrt(tx * tx + ty * ty)
            dist = dist if dist >= 1e-9 else 1e-9
            v_goal = speeds[i, t]
            u0 = speed_gain * (tx / dist * v_goal - vx)
            u1 = speed_gain * (ty / dist * v_goal - vy)
            controls[i, t, 0], controls[i, t, 1] = u0, u1
            x, y, vx, vy = _point_mass(x, y, vx, vy, u0, u1, dt, max_accel, max_speed)
            states[i, t + 1, 0], states[i, t + 1, 1] = x, y
            states[i, t + 1, 2], states[i, t + 1, 3] = vx, vy
    return controls, states


@njit(cache=True, nogil=True)
def bicycle_rollouts(
    start: np.ndarray,
    controls: np.ndarray,
    dt: float,
    length: float,
    max_steer: float,
    min_accel: float,
    max_accel: float,
    min_speed: float,
    max_speed: float,
    small: bool,
) -> np.ndarray:
    """``dynamics.rollout`` of ``N`` cars: start (N, 4), controls (N, T, 2) -> (N, T + 1, 4)."""
    n, horizon = controls.shape[0], controls.shape[1]
    out = np.empty((n, horizon + 1, 4))
    inv_lr = 1.0 / (length / 2.0)
    for i in range(n):
        x, y, psi, v = start[i, 0], start[i, 1], start[i, 2], start[i, 3]
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2], out[i, 0, 3] = x, y, psi, v
        for t in range(horizon):
            x, y, psi, v = _bicycle(x, y, psi, v, controls[i, t, 0], controls[i, t, 1], dt,
                                    inv_lr, max_steer, min_accel, max_accel, min_speed,
                                    max_speed, small)  # fmt: skip
            out[i, t + 1, 0], out[i, t + 1, 1], out[i, t + 1, 2], out[i, t + 1, 3] = x, y, psi, v
    return out


@njit(cache=True, nogil=True)
def point_mass_rollouts(
    start: np.ndarray, controls: np.ndarray, dt: float, max_accel: float, max_speed: float
) -> np.ndarray:
    """``dynamics.rollout`` of ``N`` point masses: start (N, 4), controls (N, T, 2) ->
    (N, T + 1, 4). The acceleration, then the velocity, norm-clipped; the position
    advanced by the mean velocity (``track_point_masses``' step, open loop)."""
    n, horizon = controls.shape[0], controls.shape[1]
    out = np.empty((n, horizon + 1, 4))
    for i in range(n):
        x, y, vx, vy = start[i, 0], start[i, 1], start[i, 2], start[i, 3]
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2], out[i, 0, 3] = x, y, vx, vy
        for t in range(horizon):
            u0, u1 = controls[i, t, 0], controls[i, t, 1]
            x, y, vx, vy = _point_mass(x, y, vx, vy, u0, u1, dt, max_accel, max_speed)
            out[i, t + 1, 0], out[i, t + 1, 1], out[i, t + 1, 2], out[i, t + 1, 3] = x, y, vx, vy
    return out


@njit(cache=True, nogil=True)
def _interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """``np.interp`` at one point (its branches, in its order)."""
    n = len(xp)
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n
    while lo < hi:  # the last j with xp[j] <= x
        mid = lo + ((hi - lo) >> 1)
        if x >= xp[mid]:
            lo = mid + 1
        else:
            hi = mid
    j = lo - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if math.isnan(out):
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@njit(cache=True, nogil=True)
def _segments(route: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A polyline's (P, 2) segments (S, 2), their lengths (S,) and the arc length at each
    point (P,), as ``controllers.project`` computes them."""
    n = len(route) - 1
    seg = np.empty((n, 2))
    seg_len = np.empty(n)
    cum = np.empty(n + 1)
    cum[0] = 0.0
    for s in range(n):
        seg[s, 0] = route[s + 1, 0] - route[s, 0]
        seg[s, 1] = route[s + 1, 1] - route[s, 1]
        seg_len[s] = math.hypot(seg[s, 0], seg[s, 1])
        cum[s + 1] = cum[s] + seg_len[s]
    return seg, seg_len, cum


@njit(cache=True, nogil=True)
def project(points: np.ndarray, route: np.ndarray) -> np.ndarray:
    """``controllers.project``: arc length (B,) along ``route`` (P, 2) of each point's
    (B, 2) closest route point."""
    seg, seg_len, cum = _segments(route)
    out = np.empty(len(points))
    for i in range(len(points)):
        px, py = points[i, 0], points[i, 1]
        best_d, best, best_t = np.inf, 0, 0.0
        for s in range(len(seg)):
            ax, ay = route[s, 0], route[s, 1]
            den = seg_len[s] * seg_len[s]
            t = ((px - ax) * seg[s, 0] + (py - ay) * seg[s, 1]) / (den if den >= 1e-12 else 1e-12)
            t = _clip(t, 0.0, 1.0)
            d = math.hypot(px - (ax + t * seg[s, 0]), py - (ay + t * seg[s, 1]))
            if d < best_d:
                best_d, best, best_t = d, s, t
        out[i] = cum[best] + best_t * seg_len[best]
    return out


@njit(cache=True, nogil=True)
def follow_route_cars(
    states: np.ndarray,
    route: np.ndarray,
    target_speed: np.ndarray,
    lookahead: float,
    length: float,
    speed_gain: float,
) -> np.ndarray:
    """``controllers.follow_route`` for cars: controls (B, 2) that steer states (B, 4)
    towards the route point ``lookahead`` metres past each one's projection."""
    along = project(states, route)
    cum = _segments(route)[2]
    out = np.empty((len(states), 2))
    for i in range(len(states)):
        x, y, psi, v = states[i, 0], states[i, 1], states[i, 2], states[i, 3]
        s = along[i] + lookahead
        tx = _interp(s, cum, route[:, 0]) - x
        ty = _interp(s, cum, route[:, 1]) - y
        out[i, 0], out[i, 1] = _pursue_car(tx, ty, psi, v, target_speed[i], length, speed_gain)
    return out


@njit(cache=True, nogil=True)
def car_pairs(
    robot: np.ndarray,
    human: np.ndarray,
    robot_length: float,
    robot_width: float,
    human_length: float,
    human_width: float,
    reach: float,
    far: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Centre distance and body separation of every robot x human pair of car states.

    robot : (N, K, T, 4), human : (N, M, T, 4), world ``n``'s trajectories against its own.
    Returns centre and separation, each (N, K, M, T). The separation is
    ``geometry.box_separation``'s; a pair whose centres are farther apart than
    ``far`` gets ``reach`` instead (``world.separation``'s lower bound; ``far`` = inf:
    every pair exact).
    """
    n, k, t_len = robot.shape[0], robot.shape[1], robot.shape[2]
    m = human.shape[1]
    centre = np.empty((n, k, m, t_len))
    sep = np.empty((n, k, m, t_len))
    hla, hwa, hlb, hwb = robot_length / 2, robot_width / 2, human_length / 2, human_width / 2
    for w in range(n):
        for i in range(k):
            for j in range(m):
                for t in range(t_len):
                    rx, ry, rh = robot[w, i, t, 0], robot[w, i, t, 1], robot[w, i, t, 2]
                    hx, hy, hh = human[w, j, t, 0], human[w, j, t, 1], human[w, j, t, 2]
                    gx, gy = hx - rx, hy - ry
                    d = math.sqrt(gx * gx + gy * gy)
                    centre[w, i, j, t] = d
                    if not d <= far:
                        sep[w, i, j, t] = reach
                        continue
                    sep[w, i, j, t] = _box_separation(gx, gy, rh, hh, hla, hwa, hlb, hwb)
    return centre, sep


@njit(cache=True, nogil=True)
def _car_ahead(state: np.ndarray, accel: float, horizon_s: float, steps: int,
               max_speed: float) -> np.ndarray:  # fmt: skip
    """``scripted._extrapolate`` for a car: states (steps, 4) going straight on at ``accel``."""
    sin_h, cos_h = _sincos(state[2])
    vx, vy = state[3] * cos_h, state[3] * sin_h
    speed = math.hypot(vx, vy)
    if speed > 1e-9:
        ux, uy = vx / speed, vy / speed
    else:
        ux, uy = math.cos(state[2]), math.sin(state[2])
    dt = horizon_s / steps
    out = np.empty((steps, 4))
    prev = min(max(speed, 0.0), max_speed)
    dist = 0.0
    for i in range(steps):
        v = min(max(speed + accel * dt * (i + 1.0), 0.0), max_speed)
        dist = dist + 0.5 * (prev + v) * dt if i else 0.5 * (prev + v) * dt
        out[i, 0], out[i, 1] = state[0] + dist * ux, state[1] + dist * uy
        out[i, 2], out[i, 3] = state[2], v
        prev = v
    return out


@njit(cache=True, nogil=True)
def _touch(robot: np.ndarray, human: np.ndarray, rl: float, rw: float, hl: float, hw: float,
           inflate: float, far: float) -> bool:  # fmt: skip
    """``world.collide(..., inflate)`` of two car trajectories (T, 4), anywhere along them."""
    hla, hwa, hlb, hwb = rl / 2, rw / 2, hl / 2, hw / 2
    for t in range(len(robot)):
        gx, gy = human[t, 0] - robot[t, 0], human[t, 1] - robot[t, 1]
        if not math.sqrt(gx * gx + gy * gy) <= far:
            continue
        if _box_separation(gx, gy, robot[t, 2], human[t, 2], hla, hwa, hlb, hwb) < inflate:
            return True
    return False


@njit(cache=True, nogil=True)
def car_emergencies(
    states: np.ndarray,
    controls: np.ndarray,
    reach: float,
    far: float,
    inflate: float,
    horizon_s: float,
    steps: int,
    robot: np.ndarray,
    human: np.ndarray,
) -> np.ndarray:
    """``scripted._emergency`` of ``B`` car worlds: states (B, 2, 4), controls (B, 2) ->
    (B, 2). ``robot``, ``human``: each car's (length, width, max_speed, min_accel,
    max_accel); ``reach``: the centre distance beyond which nothing can touch."""
    out = controls.copy()
    for b in range(len(states)):
        gx, gy = states[b, 0, 0] - states[b, 1, 0], states[b, 0, 1] - states[b, 1, 1]
        if math.sqrt(gx * gx + gy * gy) > reach:
            continue
        ahead = _car_ahead(states[b, 0], 0.0, horizon_s, steps, robot[2])
        if not _touches(ahead, states[b, 1], 0.0, inflate, far, horizon_s, steps, robot, human):
            continue
        braking = _touches(ahead, states[b, 1], human[3], inflate, far, horizon_s, steps,
                           robot, human)  # fmt: skip
        if braking and not _touches(ahead, states[b, 1], human[4], inflate, far, horizon_s,
                                    steps, robot, human):  # fmt: skip
            out[b, 1] = human[4]  # full ahead, steering as planned
        else:
            out[b, 0], out[b, 1] = 0.0, human[3]  # braking
    return out


@njit(cache=True, nogil=True)
def _touches(robot_ahead: np.ndarray, human: np.ndarray, accel: float, inflate: float,
             far: float, horizon_s: float, steps: int, robot: np.ndarray,
             spec: np.ndarray) -> bool:  # fmt: skip
    """``scripted._emergency``'s ``touches``: whether the human car going on at ``accel``
    would come within ``inflate`` of the robot's path ``robot_ahead``."""
    path = _car_ahead(human, accel, horizon_s, steps, spec[2])
    return _touch(robot_ahead, path, robot[0], robot[1], spec[0], spec[1], inflate, far)


@njit(cache=True, nogil=True)
def inside_any(points: np.ndarray, kinds: np.ndarray, params: np.ndarray) -> np.ndarray:
    """``geometry.inside_any``: whether points (N, 2) lie in any of the shapes, ``kinds``
    (S,) 0 for a rectangle, 1 for an annulus, with their ``params`` (S, 4)."""
    out = np.zeros(len(points), dtype=np.bool_)
    for i in range(len(points)):
        x, y = points[i, 0], points[i, 1]
        for s in range(len(kinds)):
            a, b, c, d = params[s, 0], params[s, 1], params[s, 2], params[s, 3]
            if kinds[s] == 0:
                inside = x >= a and x <= c and y >= b and y <= d
            else:
                r = math.hypot(x - a, y - b)
                inside = r >= c and r <= d
            if inside:
                out[i] = True
                break
    return out


@njit(cache=True, nogil=True)
def car_world_steps(
    states: np.ndarray, controls: np.ndarray, dt: float, specs: np.ndarray, small: np.ndarray
) -> np.ndarray:
    """``world.step_worlds`` of ``B`` worlds of two cars: states (B, 2, 4), controls
    (B, 2, 2); ``specs`` (2, 6) each car's length, max steer, min and max acceleration,
    min and max speed; ``small`` (2,) ``dynamics._sin_over_x``'s promise for each."""
    out = np.empty_like(states)
    for b in range(len(states)):
        for a in range(2):
            p = specs[a]
            x, y, psi, v = _bicycle(
                states[b, a, 0], states[b, a, 1], states[b, a, 2], states[b, a, 3],
                controls[b, a, 0], controls[b, a, 1], dt, 1.0 / (p[0] / 2.0),
                p[1], p[2], p[3], p[4], p[5], small[a],
            )  # fmt: skip
            out[b, a, 0], out[b, a, 1], out[b, a, 2], out[b, a, 3] = x, y, psi, v
    return out


@njit(cache=True, nogil=True)
def _power(x: float, p: float) -> float:
    # numpy's ``array ** p``: its fast paths for these exponents, else the C library's pow.
    if p == 2.0:
        return x * x
    if p == 1.0:
        return x
    if p == 0.5:
        return math.sqrt(x)
    if p == -1.0:
        return 1.0 / x
    if p == 0.0:
        return 1.0
    return math.pow(x, p)


@njit(cache=True, nogil=True)
def _own_cost(own: np.ndarray, w: np.ndarray, car: bool) -> float:
    """``shaped.AgentCosts.task_cost`` of one state (4,) in ``w``'s layout
    (``shaped_pairs``), up to its align term, the one that reads the other agent."""
    total = 0.0
    if w[3]:  # speed
        if car:
            sin_h, cos_h = _sincos(own[2])
            vx, vy = own[3] * cos_h * w[5], own[3] * sin_h * w[5]
        else:
            vx, vy = own[2] * w[5], own[3] * w[5]
        along = vx * w[11] + vy * w[12]
        total = total - w[3] * (along if w[4] == 1.0 else along * along)
    if w[7]:  # heading
        off = w[6] - own[2]
        total = total + w[7] * (off * off)
    if w[9] or w[10]:  # target
        dx, dy = own[0] - w[13], own[1] - w[14]
        total = total + w[9] * (dx * dx) + w[10] * (dy * dy)
    return total


@njit(cache=True, nogil=True)
def _own_costs(states: np.ndarray, w: np.ndarray, car: bool) -> np.ndarray:
    """``_own_cost`` of states (N, K, T, 4) -> (N, K, T)."""
    out = np.empty(states.shape[:3])
    for a in range(states.shape[0]):
        for b in range(states.shape[1]):
            for t in range(states.shape[2]):
                out[a, b, t] = _own_cost(states[a, b, t], w, car)
    return out


@njit(cache=True, nogil=True)
def _near_cost(d: float, w: np.ndarray) -> float:
    gap = w[0] - d
    gap = 0.0 if 0.0 >= gap else gap  # np.maximum(0.0, gap)
    return w[1] * (gap if w[2] == 1.0 else _power(gap, w[2]))


@njit(cache=True, nogil=True)
def shaped_pairs(
    robot: np.ndarray, human: np.ndarray, centre: np.ndarray,
    robot_costs: np.ndarray, human_costs: np.ndarray, robot_car: bool, human_car: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``shaped.ShapedCosts.rewards`` of every pair: robot (N, K, T, 4), human (N, M, T, 4),
    centre (N, K, M, T) -> the robot's reward, the human's and the robot's task reward,
    each (N, K, M, T). Each agent's costs (15,), ``shaped.AgentCosts.table``: near radius,
    weight and power; speed weight, power and scale; heading target and weight; align
    weight; target weights (2); speed axis (2); target (2)."""
    n, k, m, t_len = centre.shape
    r_r = np.empty(centre.shape)
    r_h = np.empty(centre.shape)
    task = np.empty(centre.shape)
    own_r = _own_costs(robot, robot_costs, robot_car)
    own_h = _own_costs(human, human_costs, human_car)
    align_r, align_h = robot_costs[8], human_costs[8]
    for w in range(n):
        for i in range(k):
            for j in range(m):
                for t in range(t_len):
                    d = centre[w, i, j, t]
                    cost_r, cost_h = own_r[w, i, t], own_h[w, j, t]
                    if align_r:
                        gap = human[w, j, t, 0] - robot[w, i, t, 0]
                        cost_r = cost_r + align_r * (gap * gap)
                    if align_h:
                        gap = robot[w, i, t, 0] - human[w, j, t, 0]
                        cost_h = cost_h + align_h * (gap * gap)
                    tr = -cost_r
                    task[w, i, j, t] = tr
                    r_r[w, i, j, t] = tr - _near_cost(d, robot_costs) if robot_costs[1] else tr
                    if human_costs[1]:
                        cost_h = cost_h + _near_cost(d, human_costs)
                    r_h[w, i, j, t] = -cost_h
    return r_r, r_h, task


def warm() -> None:
    """Compile every kernel (numba caches the machine code, so later processes load it):
    ``python -m server.sim.kernels``, which ``make`` runs before serving or testing, so
    the first trial of a fresh install, or many test processes at once, do not compile."""
    from server.sim import controllers, dynamics, geometry, scenarios, tracking, world
    from server.sim.rollout import score_pairs

    for name in scenarios.names():
        sc = scenarios.get(name)
        state = sc.sample_initial(np.random.default_rng(0))
        routes = tracking.RouteSet([sc.route("robot")])
        idx, ones = np.zeros(2, dtype=int), np.ones(2)
        u, x = tracking.track(sc.robot, state[0], routes, idx, ones, 3, sc.dt)
        if sc.robot.kind == "car":
            bounds = (np.zeros(2), ones)
            tracking.track(sc.robot, state[0], routes, idx, ones, 3, sc.dt, speed_bounds=bounds)
        for costs in (None, *[sc.reward_set(n) for n in sc.reward_sets]):
            score_pairs(sc, x[None], x[None], 0.5, costs, reach=0.5)
        dynamics.rollout(state[0], u, sc.dt, sc.robot)
        world.step_worlds(sc, state[None], np.zeros((1, 2, 2)))
        controllers.follow_route(state[1:], sc.route("human"), 1.0, sc.human)
        controllers.project(state[:, :2], sc.route("human"))
        geometry.inside_any(state[:, :2], sc.drivable)
    specs = np.ones(5)
    car_emergencies(np.zeros((1, 2, 4)), np.zeros((1, 2)), 1.0, 1.0, 0.5, 0.3, 3, specs, specs)


if __name__ == "__main__":
    warm()
