"""Simple closed-loop drivers: follow a route polyline at a target speed.

They are the building blocks of candidate manoeuvres (a route plus a speed
profile) and drive the cars of the demo. Vectorised over a batch of states
that share one route.
"""

from __future__ import annotations

import numpy as np

from server.sim.agents import AgentSpec
from server.sim.fastmath import clip
from server.sim.geometry import Shape


def project(points: np.ndarray, route: np.ndarray) -> np.ndarray:
    """Arc length ``(B,)`` along ``route (P, 2)`` of each point's closest route point."""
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


def follow_route(
    states: np.ndarray,
    route: np.ndarray,
    target_speed: np.ndarray | float,
    spec: AgentSpec,
    lookahead: float = 8.0,
    speed_gain: float = 2.0,
) -> np.ndarray:
    """Controls ``(B, 2)`` that steer ``(B, 4)`` states along ``route (P, 2)``.

    Cars: pure pursuit towards the route point ``lookahead`` metres ahead of
    the closest one, converted to a steering angle for the mid-body bicycle
    (curvature ``kappa = 2 sin(alpha) / L`` gives ``sin(beta) = kappa * lr``),
    and a proportional speed controller. Point masses: accelerate towards the
    velocity pointing at the look-ahead point with the target speed.
    """
    states = np.asarray(states, dtype=float)
    route = np.asarray(route, dtype=float)
    pos = states[:, :2]
    target = _point_at(route, project(pos, route) + lookahead)
    to_target = target - pos
    dist = np.maximum(np.hypot(to_target[:, 0], to_target[:, 1]), 1e-9)
    v_goal = np.broadcast_to(np.asarray(target_speed, dtype=float), dist.shape)
    if spec.kind == "car":
        alpha = np.arctan2(to_target[:, 1], to_target[:, 0]) - states[:, 2]
        kappa = 2.0 * np.sin(alpha) / dist
        beta = np.arcsin(clip(kappa * spec.length / 2.0, -1.0, 1.0))
        steer = np.arctan(2.0 * np.tan(beta))
        accel = speed_gain * (v_goal - states[:, 3])
        return np.stack([steer, accel], axis=-1)
    desired = to_target / dist[:, None] * v_goal[:, None]
    return speed_gain * (desired - states[:, 2:])
