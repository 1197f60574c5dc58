"""Box2D's ray cast against edge shapes, for many rays and edges at once, in Box2D's own arithmetic.

``b2World::RayCast`` with a callback that keeps the latest fraction it is given (as BipedalWalker's
lidar does) ends with the smallest fraction ``t`` over the edges ``b2EdgeShape::RayCast`` reports
a hit for: each report lowers the cast's ``maxFraction``, and an edge whose ``t`` is above it is
not reported. This module recomputes ``b2EdgeShape::RayCast`` (Box2D 2.3, as pybox2d builds it:
SSE float32, no fused multiply-add) operation by operation in numpy float32, for edges of static
bodies at the origin, so its fractions equal Box2D's bit for bit. The one case it cannot settle is
a hit at t = 0: Box2D then stops at the first such edge in its tree order, whose sign of zero this
module does not know; such rays are flagged for the caller to cast with Box2D itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

F32 = np.float32
_EPSILON = np.finfo(F32).eps  # b2_epsilon: FLT_EPSILON
_ONE, _TWO, _ZERO, _MINUS_ZERO = F32(1.0), F32(2.0), F32(0.0), F32(-0.0)


_FIELDS = ("v1x", "v1y", "rx", "ry", "nx", "ny", "rr")


@dataclass(frozen=True)
class Edges:
    """Edge shapes as Box2D stores them (float32), with what ``RayCast`` derives from each edge alone.

    ``data[i]`` holds field i of ``_FIELDS`` for every edge: vertex v1, r = v2 - v1, the unit normal
    (r.y, -r.x) as ``b2Vec2::Normalize`` leaves it, rr = dot(r, r).
    """

    data: np.ndarray  # (7, *edges_shape) float32

    def take(self, index: tuple) -> Edges:
        """The edges at a numpy index into ``edges_shape`` (one gather for all fields)."""
        return Edges(self.data[(slice(None), *index)])

    def __getattr__(self, name: str) -> np.ndarray:
        if name in _FIELDS:
            return self.data[_FIELDS.index(name)]
        raise AttributeError(name)


def polyline_edges(x: np.ndarray, y: np.ndarray) -> Edges:
    """The edges (x[i], y[i]) -> (x[i+1], y[i+1]) along the last axis of polylines given in float64.

    Box2D's vertices are float32; pybox2d rounds each coordinate to the nearest one.
    """
    x, y = np.asarray(x), np.asarray(y)
    return segment_edges(x[..., :-1], y[..., :-1], x[..., 1:], y[..., 1:])


def segment_edges(x1: np.ndarray, y1: np.ndarray, x2: np.ndarray, y2: np.ndarray) -> Edges:
    """Edges from (x1, y1) to (x2, y2), element by element (coordinates rounded to float32)."""
    v1x, v1y, v2x, v2y = (np.asarray(a, dtype=np.float64).astype(F32) for a in (x1, y1, x2, y2))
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
    return Edges(np.stack([v1x, v1y, rx, ry, nx, ny, rr]))


def to_static_frame(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (float32) in the frame of a static body at the origin, as ``b2MulT(q, p - 0)`` computes it.

    With q = (s = 0, c = 1) this is the identity except for the sign of a zero coordinate.
    """
    return _ONE * x + _ZERO * y, _MINUS_ZERO * x + _ONE * y


def numerators(p1x: np.ndarray, p1y: np.ndarray, edges: Edges) -> np.ndarray:
    """dot(normal, v1 - p1) for rays starting at p1 (float32, in the edges' frame), elementwise."""
    return edges.nx * (edges.v1x - p1x) + edges.ny * (edges.v1y - p1y)


def hit_fractions(
    p1x: np.ndarray, p1y: np.ndarray, p2x: np.ndarray, p2y: np.ndarray, edges: Edges, numerator: np.ndarray
) -> np.ndarray:
    """For each (ray, edge) pair: t where ``b2EdgeShape::RayCast`` reports a hit, else a value above 1.

    Points are float32 in the edges' frame (``to_static_frame``) and finite; edges have a finite
    rr; ``numerator`` is ``numerators(p1x, p1y, edges)``; everything broadcasts elementwise. A
    ray's cast ends at min(1, the smallest of its pairs' values): each report lowers the cast's
    maxFraction (from 1), and only hits at or below it are reported. A result of 0 may differ
    from Box2D's in its sign: cast such rays with Box2D.
    """
    dx, dy = p2x - p1x, p2y - p1y
    e = edges
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = numerator / (e.nx * dx + e.ny * dy)
        s = ((p1x + t * dx - e.v1x) * e.rx + (p1y + t * dy - e.v1y) * e.ry) / e.rr
    # Box2D rejects a zero denominator, t < 0, t > maxFraction, rr = 0, s < 0 and s > 1. Here: a zero
    # denominator makes t infinite or NaN, and s then infinite or NaN; an edge with rr = 0 has a
    # zero normal (segment_edges), so a zero denominator; for finite points, s is never NaN when t
    # is finite.
    return np.where((t >= _ZERO) & (s >= _ZERO) & (s <= _ONE), t, _TWO)
