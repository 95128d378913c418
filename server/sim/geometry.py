"""Exact geometry over batches: oriented rectangles, discs, drivable regions.

All functions broadcast over leading batch axes ``...``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from server.sim import kernels
from server.sim.fastmath import clip, norm2, sincos


def box_corners(center: np.ndarray, heading: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners ``(..., 4, 2)`` of oriented rectangles, counter-clockwise.

    ``center`` is ``(..., 2)``, ``heading`` ``(...)``; ``length`` runs along
    the heading, ``width`` across it.
    """
    s, c = sincos(heading)
    s, c = s[..., None], c[..., None]
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * [length / 2, width / 2]
    # Rotate each local corner by the heading: (lx c - ly s, lx s + ly c).
    x = local[:, 0] * c - local[:, 1] * s
    y = local[:, 0] * s + local[:, 1] * c
    return np.stack([x, y], axis=-1) + np.asarray(center)[..., None, :]


def _sat_margins(
    ca: np.ndarray, ha: np.ndarray, la: float, wa: float,
    cb: np.ndarray, hb: np.ndarray, lb: float, wb: float,
    trig: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Separating-axis margins, four ``(...)`` arrays: positive on an axis that separates.

    Axes are both rectangles' edge normals (the complete set for two
    rectangles). Margin = |centre offset projected| - (sum of projected radii).
    """
    d = np.asarray(cb) - np.asarray(ca)
    if trig is None:
        sin_a, cos_a = sincos(ha)
        sin_b, cos_b = sincos(hb)
    else:
        sin_a, cos_a, sin_b, cos_b = trig
    # |cos| and |sin| of the relative heading, from the angle-difference identities.
    c = np.abs(cos_b * cos_a + sin_b * sin_a)
    s = np.abs(sin_b * cos_a - cos_b * sin_a)
    dx, dy = d[..., 0], d[..., 1]
    hla, hwa, hlb, hwb = la / 2, wa / 2, lb / 2, wb / 2
    return (
        np.abs(dx * cos_a + dy * sin_a) - (hla + hlb * c + hwb * s),
        np.abs(dy * cos_a - dx * sin_a) - (hwa + hlb * s + hwb * c),
        np.abs(dx * cos_b + dy * sin_b) - (hlb + hla * c + hwa * s),
        np.abs(dy * cos_b - dx * sin_b) - (hwb + hla * s + hwa * c),
    )


def boxes_overlap(
    ca: np.ndarray, ha: np.ndarray, la: float, wa: float,
    cb: np.ndarray, hb: np.ndarray, lb: float, wb: float,
) -> np.ndarray:  # fmt: skip
    """Whether the interiors of two oriented rectangles intersect, ``(...)`` bool.

    Exact separating-axis test; rectangles that only touch do not overlap.
    """
    m1, m2, m3, m4 = _sat_margins(ca, ha, la, wa, cb, hb, lb, wb)
    return (m1 < 0.0) & (m2 < 0.0) & (m3 < 0.0) & (m4 < 0.0)


def box_separation(
    ca: np.ndarray, ha: np.ndarray, la: float, wa: float,
    cb: np.ndarray, hb: np.ndarray, lb: float, wb: float,
) -> np.ndarray:  # fmt: skip
    """How far both rectangles may grow (on every side) before they overlap, ``(...)``.

    Growing each rectangle by ``g`` on every side lowers every separating-axis
    margin by ``g * (1 + |cos| + |sin|)`` of the relative heading, so
    ``boxes_overlap`` of the grown pair is exactly ``box_separation < g``, and
    a negative value means they overlap already. One call answers the
    overlap question for every safety margin and coordination radius at once.
    """
    sin_a, cos_a = sincos(ha)
    sin_b, cos_b = sincos(hb)
    c = np.abs(cos_b * cos_a + sin_b * sin_a)
    s = np.abs(sin_b * cos_a - cos_b * sin_a)
    m1, m2, m3, m4 = _sat_margins(ca, ha, la, wa, cb, hb, lb, wb, (sin_a, cos_a, sin_b, cos_b))
    return np.maximum(np.maximum(m1, m2), np.maximum(m3, m4)) / (1.0 + c + s)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance ``(...)`` from points ``(..., 2)`` to segments ``a``-``b`` ``(..., 2)``."""
    ab = b - a
    ap = p - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
    t = clip(np.sum(ap * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return norm2(p - closest)


def box_distance(
    ca: np.ndarray, ha: np.ndarray, la: float, wa: float,
    cb: np.ndarray, hb: np.ndarray, lb: float, wb: float,
) -> np.ndarray:  # fmt: skip
    """Euclidean distance ``(...)`` between two oriented rectangles (0 if they overlap).

    For disjoint convex polygons the minimum is attained between a vertex of
    one and an edge of the other, so it is the least of the 2 x 4 x 4
    vertex-edge distances.
    """
    pa = box_corners(ca, ha, la, wa)
    pb = box_corners(cb, hb, lb, wb)

    def vertex_edge(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        verts = p[..., :, None, :]  # (..., 4, 1, 2)
        starts = q[..., None, :, :]  # (..., 1, 4, 2)
        ends = np.roll(q, -1, axis=-2)[..., None, :, :]
        return _point_segment_distance(verts, starts, ends).min(axis=(-2, -1))

    dist = np.minimum(vertex_edge(pa, pb), vertex_edge(pb, pa))
    return np.where(boxes_overlap(ca, ha, la, wa, cb, hb, lb, wb), 0.0, dist)


def disc_distance(ca: np.ndarray, ra: float, cb: np.ndarray, rb: float) -> np.ndarray:
    """Signed gap ``(...)`` between two discs (negative when they overlap)."""
    d = np.asarray(cb) - np.asarray(ca)
    return norm2(d) - (ra + rb)


@dataclass(frozen=True)
class Shape:
    """An axis-aligned rectangle or an annulus (ring), the bricks of a road.

    ``rect``: ``params = (x0, y0, x1, y1)``. ``annulus``: ``params = (cx, cy,
    r_inner, r_outer)``.
    """

    kind: Literal["rect", "annulus"]
    params: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        if self.kind not in ("rect", "annulus"):
            raise ValueError(f"shape kind must be 'rect' or 'annulus', not {self.kind!r}")
        a, b, c, d = self.params
        if self.kind == "rect" and not (a < c and b < d):
            raise ValueError(f"rect needs x0 < x1 and y0 < y1, got {self.params}")
        if self.kind == "annulus" and not (0 <= c < d):
            raise ValueError(f"annulus needs 0 <= r_inner < r_outer, got {self.params}")

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether points ``(..., 2)`` lie inside (boundary included), ``(...)`` bool."""
        x, y = points[..., 0], points[..., 1]
        a, b, c, d = self.params
        if self.kind == "rect":
            return (x >= a) & (x <= c) & (y >= b) & (y <= d)
        r = np.hypot(x - a, y - b)
        return (r >= c) & (r <= d)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "params": list(self.params)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Shape:
        return cls(kind=data["kind"], params=tuple(float(v) for v in data["params"]))


def inside_any(points: np.ndarray, shapes: tuple[Shape, ...]) -> np.ndarray:
    """Whether points ``(..., 2)`` lie in the union of ``shapes``, ``(...)`` bool
    (compiled, the same as ``inside_any_reference``)."""
    if not kernels.compiled():
        return inside_any_reference(points, shapes)
    points = np.asarray(points, dtype=float)
    kinds, params = _shape_table(shapes)
    flat = kernels.inside_any(np.ascontiguousarray(points).reshape(-1, 2), kinds, params)
    return flat.reshape(points.shape[:-1])


@functools.lru_cache(maxsize=64)
def _shape_table(shapes: tuple[Shape, ...]) -> tuple[np.ndarray, np.ndarray]:
    kinds = np.array([0 if s.kind == "rect" else 1 for s in shapes], dtype=np.int64)
    return kinds, np.array([s.params for s in shapes], dtype=float).reshape(-1, 4)


def inside_any_reference(points: np.ndarray, shapes: tuple[Shape, ...]) -> np.ndarray:
    """``inside_any`` in numpy, one shape at a time."""
    points = np.asarray(points, dtype=float)
    result = np.zeros(points.shape[:-1], dtype=bool)
    for shape in shapes:  # a handful of road bricks, not a hot batch axis
        result |= shape.contains(points)
    return result
