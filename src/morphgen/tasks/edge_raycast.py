"""Box2D's ray cast against edge shapes, for many rays and edges at once, in Box2D's own arithmetic.

``b2World::RayCast`` with a callback that keeps the latest fraction it is given (as BipedalWalker's
lidar does) ends with the smallest fraction ``t`` over the edges ``b2EdgeShape::RayCast`` reports
a hit for: each report lowers the cast's ``maxFraction`` (from 1), and an edge whose ``t`` is above
it is not reported. This module recomputes ``b2EdgeShape::RayCast`` (Box2D 2.3, as pybox2d builds
it: SSE float32, no fused multiply-add) operation by operation in numpy float32, for edges of
static bodies at the origin, so its fractions equal Box2D's bit for bit. The one case it cannot
settle is a hit at t = 0: Box2D then stops at the first such edge in its tree order, whose sign of
zero this module does not know; callers cast such rays with Box2D itself.

Points are stacked ``(2, ...)`` arrays (x, y). An edge is 7 float32 numbers (``FIELDS``): vertex
v1, r = v2 - v1, the unit normal (r.y, -r.x) as ``b2Vec2::Normalize`` leaves it, and rr = dot(r, r).
Tables of edges keep the 7 numbers last (one edge is contiguous); the arithmetic takes them first.
"""

from __future__ import annotations

import numpy as np

F32 = np.float32
FIELDS = ("v1x", "v1y", "rx", "ry", "nx", "ny", "rr")
_EPSILON = np.finfo(F32).eps  # b2_epsilon: FLT_EPSILON
_ONE, _TWO, _ZERO = F32(1.0), F32(2.0), F32(0.0)
# b2MulT(q, v) = (c*x + s*y, -s*x + c*y) for a body at angle 0 (s = 0, c = 1), as two stacked rows.
_C = np.array([1.0, 1.0], dtype=F32)
_S = np.array([0.0, -0.0], dtype=F32)


def polyline_edges(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The edges (x[i], y[i]) -> (x[i+1], y[i+1]) along the last axis of polylines given in float64.

    Returns (..., n_points - 1, 7) float32; pybox2d rounds each coordinate to the nearest float32.
    """
    x, y = (np.asarray(a, dtype=np.float64).astype(F32) for a in (x, y))
    v1x, v1y, v2x, v2y = x[..., :-1], y[..., :-1], x[..., 1:], y[..., 1:]
    rx, ry = v2x - v1x, v2y - v1y
    nx, ny = ry, -rx
    length = np.sqrt(nx * nx + ny * ny)
    keep = length < _EPSILON  # Normalize() leaves a too-short vector as it is
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = _ONE / length
        nx = np.where(keep, nx, nx * inv)
        ny = np.where(keep, ny, ny * inv)
    rr = rx * rx + ry * ry
    # RayCast gives up on an edge with rr = 0; a zero normal gives it a zero denominator, so the
    # same outcome.
    nx, ny = np.where(rr == _ZERO, _ZERO, nx), np.where(rr == _ZERO, _ZERO, ny)
    return np.stack([v1x, v1y, rx, ry, nx, ny, rr], axis=-1)


def to_static_frame(points: np.ndarray) -> np.ndarray:
    """Stacked float32 points (2, ...) in the frame of a static body at the origin: ``b2MulT(q, p - 0)``.

    With q = (s = 0, c = 1) this is the identity except for the sign of a zero coordinate.
    """
    shape = (2,) + (1,) * (points.ndim - 1)
    return _C.reshape(shape) * points + _S.reshape(shape) * points[::-1]


def numerators(p1: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """dot(normal, v1 - p1) for rays from p1 (stacked, in the edges' frame); ``edges`` fields first."""
    diff = edges[0:2] - p1
    diff *= edges[4:6]
    return diff[0] + diff[1]


def hit_fractions(p1: np.ndarray, p2: np.ndarray, edges: np.ndarray, numerator: np.ndarray) -> np.ndarray:
    """For each (ray, edge) pair: t where ``b2EdgeShape::RayCast`` reports a hit, else a value above 1.

    ``p1``, ``p2``: stacked float32 points in the edges' frame (``to_static_frame``), finite;
    ``edges``: fields first, with finite rr; ``numerator``: ``numerators(p1, edges)``; all broadcast
    elementwise. A ray's cast ends at min(1, the smallest of its pairs' values). A result of 0 may
    differ from Box2D's in its sign: cast such rays with Box2D.
    """
    d = p2 - p1
    normal_d = edges[4:6] * d
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = numerator / (normal_d[0] + normal_d[1])
        q = t * d
        q += p1
        q -= edges[0:2]
        q *= edges[2:4]
        s = q[0] + q[1]
        s /= edges[6]
    # Box2D rejects a zero denominator, t < 0, t > maxFraction, rr = 0, s < 0 and s > 1. Here: a zero
    # denominator makes t infinite or NaN, and s then infinite or NaN; an edge with rr = 0 has a
    # zero normal (polyline_edges), so a zero denominator; for finite points, s is never NaN when t
    # is finite.
    return np.where((t >= _ZERO) & (s >= _ZERO) & (s <= _ONE), t, _TWO)
