"""Simple closed-loop drivers: follow a route polyline at a target speed.

They are the building blocks of candidate manoeuvres (a route plus a speed
profile) and drive the cars of the demo. Vectorised over a batch of states
that share one route.
"""

from __future__ import annotations

import numpy as np

from server.sim import kernels
from server.sim.agents import AgentSpec
from server.sim.fastmath import clip, norm2, sincos
from server.sim.geometry import Shape


def project(points: np.ndarray, route: np.ndarray) -> np.ndarray:
    """Arc length ``(B,)`` along ``route (P, 2)`` of each point's closest route point
    (compiled, bit for bit ``project_reference``)."""
    if not kernels.compiled():
        return project_reference(points, route)
    points = np.ascontiguousarray(points, dtype=float)
    return kernels.project(points, np.ascontiguousarray(route, dtype=float))


def project_reference(points: np.ndarray, route: np.ndarray) -> np.ndarray:
    """``project`` in numpy, every point against every segment at once."""
    a, b = route[:-1], route[1:]  # (S, 2) segments
    seg = b - a
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    rel = points[:, None, :] - a[None]  # (B, S, 2)
    t = clip((rel * seg).sum(-1) / np.maximum(seg_len**2, 1e-12), 0.0, 1.0)
    closest = a[None] + t[..., None] * seg[None]
    dist = np.hypot(*np.moveaxis(points[:, None, :] - closest, -1, 0))
    best = dist.argmin(axis=1)
    rows = np.arange(points.shape[0])
    return cum[best] + t[rows, best] * seg_len[best]


def zone_span(route: np.ndarray, zone: Shape, spacing: float = 0.1) -> tuple[float, float] | None:
    """Arc lengths ``(enter, leave)`` between which ``route (P, 2)`` runs inside ``zone``."""
    seg = np.diff(route, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    s = np.arange(0.0, cum[-1], spacing)
    inside = zone.contains(_point_at(route, s))
    if not inside.any():
        return None
    return float(s[inside.argmax()]), float(s[inside][-1])


def _point_at(route: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points ``(B, 2)`` at arc lengths ``s (B,)`` along ``route``, clamped to its ends."""
    seg = np.diff(route, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    return np.stack([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])], axis=-1)


def pursue(
    states: np.ndarray,
    target: np.ndarray,
    target_speed: np.ndarray | float,
    spec: AgentSpec,
    speed_gain: float = 2.0,
) -> np.ndarray:
    """Controls ``(B, 2)`` that take ``(B, 4)`` states towards look-ahead points ``(B, 2)``.

    Cars: pure pursuit, converted to a steering angle for the mid-body bicycle
    (curvature ``kappa = 2 sin(alpha) / L`` gives ``sin(beta) = kappa * lr``),
    and a proportional speed controller. Point masses: accelerate towards the
    velocity pointing at the target with the target speed. The one steering law
    of every route-following agent: the scripted humans and the demo call it
    through ``follow_route``, the planners' candidates through ``tracking.track``.
    """
    to = target - states[:, :2]
    dist = np.maximum(norm2(to), 1e-9)
    v_goal = np.broadcast_to(np.asarray(target_speed, dtype=float), dist.shape)
    if spec.kind == "car":
        sin_h, cos_h = sincos(states[:, 2])
        # sin of the bearing to the target relative to the heading, without atan2:
        # this runs once per step for every candidate of a plan.
        sin_alpha = (cos_h * to[:, 1] - sin_h * to[:, 0]) / dist
        sin_beta = clip(sin_alpha * spec.length / dist, -1.0, 1.0)  # kappa * lr
        tan_beta = sin_beta / np.sqrt(1.0 - sin_beta * sin_beta + 1e-300)
        return np.stack([np.arctan(2.0 * tan_beta), speed_gain * (v_goal - states[:, 3])], axis=-1)
    desired = to / dist[:, None] * v_goal[:, None]
    return speed_gain * (desired - states[:, 2:])


def follow_route(
    states: np.ndarray,
    route: np.ndarray,
    target_speed: np.ndarray | float,
    spec: AgentSpec,
    lookahead: float = 8.0,
    speed_gain: float = 2.0,
) -> np.ndarray:
    """Controls ``(B, 2)`` that steer ``(B, 4)`` states along ``route (P, 2)``.

    Pure pursuit (``pursue``) of the route point ``lookahead`` metres ahead of
    the closest one. The closest point is the exact projection onto the
    polyline: one agent per call, where ``tracking.RouteSet``'s sampled routes
    serve the thousands of candidates a plan rolls out. Cars run compiled
    (``kernels``), bit for bit ``follow_route_reference``.
    """
    states = np.asarray(states, dtype=float)
    route = np.asarray(route, dtype=float)
    if spec.kind != "car" or not kernels.compiled():
        return follow_route_reference(states, route, target_speed, spec, lookahead, speed_gain)
    speeds = np.broadcast_to(np.asarray(target_speed, dtype=float), len(states))
    return kernels.follow_route_cars(
        np.ascontiguousarray(states), np.ascontiguousarray(route),
        np.ascontiguousarray(speeds), lookahead, spec.length, speed_gain,
    )  # fmt: skip


def follow_route_reference(
    states: np.ndarray,
    route: np.ndarray,
    target_speed: np.ndarray | float,
    spec: AgentSpec,
    lookahead: float = 8.0,
    speed_gain: float = 2.0,
) -> np.ndarray:
    """``follow_route`` in numpy, whole arrays at a time."""
    target = _point_at(route, project_reference(states[:, :2], route) + lookahead)
    return pursue(states, target, target_speed, spec, speed_gain)
