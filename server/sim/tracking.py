"""Manoeuvres as action sequences: route tracking for many candidates at once.

A manoeuvre is a route (a polyline of the scenario) and a target speed. Since
each agent's dynamics do not depend on the other agent, tracking a route is
an open-loop action sequence once it has been rolled out from the current
state; planners enumerate and pair such sequences.
"""

from __future__ import annotations

import numpy as np

from server.sim import dynamics, kernels
from server.sim.agents import AgentSpec
from server.sim.controllers import pursue
from server.sim.fastmath import clip, norm2

WINDOW_M = 3.0
"""Metres of travel between look-ups that the nearest-sample search covers (a car at 8 m/s
over a 0.3 s planning step goes 2.4 m)."""


class RouteSet:
    """Routes resampled every ``spacing`` metres of arc length and padded to one length.

    ``points`` is ``(R, P, 2)``; a route shorter than the longest repeats its
    end point. Projecting onto a route is then a nearest-sample search and
    looking ahead an index offset: a handful of numpy calls per step, which
    is what a planning step's budget allows.
    """

    def __init__(self, routes: list[np.ndarray], spacing: float = 0.5) -> None:
        self.routes = [np.asarray(r, dtype=float) for r in routes]
        self.spacing = spacing
        dense = []
        for r in self.routes:
            seg = np.diff(r, axis=0)
            cum = np.concatenate([[0.0], np.cumsum(norm2(seg))])
            s = np.append(np.arange(0.0, cum[-1], spacing), cum[-1])
            dense.append(np.stack([np.interp(s, cum, r[:, 0]), np.interp(s, cum, r[:, 1])], -1))
        longest = max(len(d) for d in dense)
        self.points = np.stack(
            [np.concatenate([d, np.repeat(d[-1:], longest - len(d), axis=0)]) for d in dense]
        )
        # Coordinate tables, flat too: gathering with flat indices (np.take) costs a
        # fraction of 2-D fancy indexing at these sizes.
        self.x, self.y = (
            np.ascontiguousarray(self.points[..., 0]),
            np.ascontiguousarray(self.points[..., 1]),
        )
        self.flat_x, self.flat_y = self.x.ravel(), self.y.ravel()

    @classmethod
    def concat(cls, a: RouteSet, b: RouteSet) -> RouteSet:
        """The routes of ``a`` followed by those of ``b`` (indices of ``b`` shift by ``len(a)``)."""
        return cls([*a.routes, *b.routes], a.spacing)

    def select(self, idx: np.ndarray) -> _Selected:
        """The routes of ``K`` manoeuvres, for a whole rollout."""
        return _Selected(self, np.asarray(idx))


class _Selected:
    """Where each of ``K`` manoeuvres is along its route.

    The first look-up searches every sample, once per distinct route and position
    (a planner's candidates share a handful); later ones search a window around
    the last nearest sample, wide enough for ``window_m`` metres of travel between
    look-ups, which keeps a step's cost independent of the route's length. The
    default 3 m covers a car at 8 m/s over a 0.3 s planning step (2.4 m).
    """

    def __init__(self, routes: RouteSet, idx: np.ndarray, window_m: float = WINDOW_M) -> None:
        self.routes = routes
        self.idx = idx
        self.last = routes.points.shape[1] - 1
        self._base = idx * routes.points.shape[1]
        half = int(np.ceil(window_m / routes.spacing))
        self._offsets = np.arange(-half, half + 1)
        self._nearest: np.ndarray | None = None

    def lookahead_points(self, pos: np.ndarray, ahead: float) -> np.ndarray:
        """Points ``(K, 2)`` about ``ahead`` metres past each position's nearest route sample."""
        rs, last = self.routes, self.last
        if self._nearest is None:
            key = np.concatenate([self.idx[:, None].astype(float), pos], axis=1)
            distinct, back = np.unique(key, axis=0, return_inverse=True)
            route = distinct[:, 0].astype(int)
            gx, gy = rs.x[route] - distinct[:, 1:2], rs.y[route] - distinct[:, 2:3]
            nearest = (gx * gx + gy * gy).argmin(axis=1)[back.reshape(-1)]
        else:
            cols = clip(self._nearest[:, None] + self._offsets, 0, last)
            flat = cols + self._base[:, None]
            gx = np.take(rs.flat_x, flat) - pos[:, 0:1]
            gy = np.take(rs.flat_y, flat) - pos[:, 1:2]
            best = self._offsets[(gx * gx + gy * gy).argmin(axis=1)]
            nearest = clip(self._nearest + best, 0, last)
        self._nearest = nearest
        j = np.minimum(nearest + round(ahead / rs.spacing), last) + self._base
        return np.stack([np.take(rs.flat_x, j), np.take(rs.flat_y, j)], axis=-1)


def track(
    spec: AgentSpec,
    start: np.ndarray,
    routes: RouteSet,
    route_idx: np.ndarray,
    speeds: np.ndarray,
    horizon: int,
    dt: float,
    lookahead: float = 8.0,
    speed_gain: float = 2.0,
    speed_bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Roll out ``K`` route-tracking manoeuvres of one agent from one start state.

    Parameters
    ----------
    start : (4,) the agent's current state, or (K, 4) one per manoeuvre.
    route_idx : (K,) route of each manoeuvre (index into ``routes``).
    speeds : (K,) target speed of each manoeuvre, or (K, horizon) speed profiles.
    speed_bounds : (K,) minimum and maximum speeds of each manoeuvre's car, when cars of
        one body but different speed limits are tracked together (see
        ``dynamics.bicycle_step``).

    Returns
    -------
    controls : (K, horizon, 2) the action sequences.
    states : (K, horizon + 1, 4) the trajectories they produce.

    The loop runs compiled (``kernels``), bit for bit ``track_reference``.
    """
    if not kernels.compiled():
        return track_reference(spec, start, routes, route_idx, speeds, horizon, dt, lookahead,
                               speed_gain, speed_bounds)  # fmt: skip
    idx = np.asarray(route_idx)
    k = len(idx)
    speeds = np.ascontiguousarray(
        np.broadcast_to(np.asarray(speeds, float).reshape(k, -1), (k, horizon))
    )
    start = np.ascontiguousarray(np.broadcast_to(np.asarray(start, float), (k, 4)))
    points = routes.points.shape[1]
    base = (idx * points).astype(np.int64)
    ahead, half = round(lookahead / routes.spacing), int(np.ceil(WINDOW_M / routes.spacing))
    if spec.kind != "car":
        return kernels.track_point_masses(
            start, routes.flat_x, routes.flat_y, base, points - 1, ahead, half, speeds, dt,
            spec.max_accel, spec.max_speed, speed_gain,
        )  # fmt: skip
    if speed_bounds is None:
        lo, hi = np.full(k, float(spec.min_speed)), np.full(k, float(spec.max_speed))
    else:
        lo, hi = (np.ascontiguousarray(np.broadcast_to(np.asarray(b, float), k))
                  for b in speed_bounds)  # fmt: skip
    small = dynamics._max_half_turn(spec, dt) < dynamics.SMALL_TURN
    return kernels.track_cars(
        start, routes.flat_x, routes.flat_y, base, points - 1, ahead, half, speeds, dt,
        spec.length, spec.max_steer, spec.min_accel, spec.max_accel, lo, hi, small, speed_gain,
    )  # fmt: skip


def track_reference(
    spec: AgentSpec,
    start: np.ndarray,
    routes: RouteSet,
    route_idx: np.ndarray,
    speeds: np.ndarray,
    horizon: int,
    dt: float,
    lookahead: float = 8.0,
    speed_gain: float = 2.0,
    speed_bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``track`` in numpy, one step at a time for every manoeuvre (the same parameters
    and returns): the reference its compiled loop is checked against.
    """
    k = len(route_idx)
    speeds = np.broadcast_to(np.asarray(speeds, float).reshape(k, -1), (k, horizon))
    states = np.empty((k, horizon + 1, 4))
    controls = np.empty((k, horizon, 2))
    states[:, 0] = start
    selected = routes.select(route_idx)
    for t in range(horizon):
        s = states[:, t]
        target = selected.lookahead_points(s[:, :2], lookahead)
        controls[:, t] = pursue(s, target, speeds[:, t], spec, speed_gain)
        if speed_bounds is None:
            states[:, t + 1] = dynamics.step(s, controls[:, t], dt, spec)
        else:
            states[:, t + 1] = dynamics.bicycle_step(s, controls[:, t], dt, spec, speed_bounds)
    return controls, states
