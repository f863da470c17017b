"""Exact distance kernels between points, segments and wall segments (numpy and compiled numba).

The numba kernels repeat the numpy kernels' floating-point operations one for one, so that either
gives the same numbers; `segments_clear` is `segment_segment_distance` with a bounding-box cull and
an early exit, for the visibility checks of path smoothing (thousands of segments against hundreds
of walls). The numpy `segment_segment_distance` stays as its reference (the tests compare the two).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["nearest_segment_distance", "point_segment_distance", "segment_segment_distance", "segments_clear"]


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances [n, K] from points [n, 2] to segments [K, 4] (x1, y1, x2, y2)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    ax, ay = s[:, 0], s[:, 1]
    dx, dy = s[:, 2] - ax, s[:, 3] - ay
    len2 = dx * dx + dy * dy
    inv = np.where(len2 > 0.0, 1.0 / np.where(len2 > 0.0, len2, 1.0), 0.0)
    px = p[:, 0:1] - ax
    py = p[:, 1:2] - ay
    t = np.clip((px * dx + py * dy) * inv, 0.0, 1.0)
    ex = px - t * dx
    ey = py - t * dy
    return np.sqrt(ex * ex + ey * ey)


@njit(cache=True, error_model="numpy")
def nearest_segment_distance(points, segments):  # pragma: no cover - compiled
    """min over segments of `point_segment_distance` [n], with the same floating-point operations."""
    n, k = len(points), len(segments)
    out = np.full(n, np.inf)
    for j in range(k):
        ax, ay = segments[j, 0], segments[j, 1]
        dx, dy = segments[j, 2] - ax, segments[j, 3] - ay
        len2 = dx * dx + dy * dy
        inv = 1.0 / len2 if len2 > 0.0 else 0.0
        for i in range(n):
            px = points[i, 0] - ax
            py = points[i, 1] - ay
            t = min(max((px * dx + py * dy) * inv, 0.0), 1.0)
            ex = px - t * dx
            ey = py - t * dy
            d = math.sqrt(ex * ex + ey * ey)
            if d < out[i]:
                out[i] = d
    return out


def segment_segment_distance(a: np.ndarray, b: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances [m, K] between segments a[m]->b[m] and segments [K, 4] (0 where they intersect)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    c, d = s[:, 0:2], s[:, 2:4]
    own = np.concatenate([a, b], axis=1)
    dist = np.minimum(point_segment_distance(a, s), point_segment_distance(b, s))
    dist = np.minimum(dist, point_segment_distance(c, own).T)
    dist = np.minimum(dist, point_segment_distance(d, own).T)

    def cross(ox, oy, ux, uy, vx, vy):
        return (ux - ox) * (vy - oy) - (uy - oy) * (vx - ox)

    ax_, ay_ = a[:, 0:1], a[:, 1:2]
    bx_, by_ = b[:, 0:1], b[:, 1:2]
    cx, cy, dx, dy = c[:, 0], c[:, 1], d[:, 0], d[:, 1]
    o1 = cross(ax_, ay_, bx_, by_, cx, cy)
    o2 = cross(ax_, ay_, bx_, by_, dx, dy)
    o3 = cross(cx, cy, dx, dy, ax_, ay_)
    o4 = cross(cx, cy, dx, dy, bx_, by_)
    crossing = (o1 * o2 < 0.0) & (o3 * o4 < 0.0)
    dist[crossing] = 0.0
    return dist


@njit(cache=True, error_model="numpy")
def _point_segment(px, py, ax, ay, dx, dy, inv):  # pragma: no cover - compiled
    """`point_segment_distance` of one point to one segment (a, direction d, 1 / |d|^2), same operations."""
    qx = px - ax
    qy = py - ay
    t = min(max((qx * dx + qy * dy) * inv, 0.0), 1.0)
    ex = qx - t * dx
    ey = qy - t * dy
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True, error_model="numpy")
def _inverse_length2(dx, dy):  # pragma: no cover - compiled
    len2 = dx * dx + dy * dy
    return 1.0 / len2 if len2 > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def _segments_clear(a, b, walls, clearance, cull):  # pragma: no cover - compiled
    m, k = len(a), len(walls)
    out = np.ones(m, dtype=np.bool_)
    for i in range(m):
        ax, ay, bx, by = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        ox, oy = bx - ax, by - ay
        own_inv = _inverse_length2(ox, oy)
        lo_x, hi_x = min(ax, bx), max(ax, bx)
        lo_y, hi_y = min(ay, by), max(ay, by)
        for j in range(k):
            cx, cy, ex, ey = walls[j, 0], walls[j, 1], walls[j, 2], walls[j, 3]
            gap = max(min(cx, ex) - hi_x, lo_x - max(cx, ex), min(cy, ey) - hi_y, lo_y - max(cy, ey))
            if gap > cull:  # farther than the clearance: cannot block
                continue
            wx, wy = ex - cx, ey - cy
            w_inv = _inverse_length2(wx, wy)
            d = min(_point_segment(ax, ay, cx, cy, wx, wy, w_inv), _point_segment(bx, by, cx, cy, wx, wy, w_inv))
            d = min(d, _point_segment(cx, cy, ax, ay, ox, oy, own_inv))
            d = min(d, _point_segment(ex, ey, ax, ay, ox, oy, own_inv))
            o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
            o2 = (bx - ax) * (ey - ay) - (by - ay) * (ex - ax)
            o3 = (ex - cx) * (ay - cy) - (ey - cy) * (ax - cx)
            o4 = (ex - cx) * (by - cy) - (ey - cy) * (bx - cx)
            if o1 * o2 < 0.0 and o3 * o4 < 0.0:
                d = 0.0
            if not (d >= clearance and d > 0.0):
                out[i] = False
                break
    return out


def segments_clear(a: np.ndarray, b: np.ndarray, walls: np.ndarray, clearance: float) -> np.ndarray:
    """bool [m]: segment a[m] -> b[m] keeps at least ``clearance`` (and more than 0) from every wall
    segment [K, 4]: ``segment_segment_distance(a, b, walls).min(axis=1)`` compared, without the matrix.

    A wall whose bounding box lies farther than the clearance from the segment's (by a relative 1e-9)
    is skipped: its distance is larger than the clearance, so the answer is the same.
    """
    a = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.ascontiguousarray(b, dtype=np.float64).reshape(-1, 2)
    walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
    if len(a) != len(b):
        raise ValueError(f"segments_clear: a has {len(a)} points, b has {len(b)}")
    clearance = float(clearance)
    cull = clearance * (1.0 + 1e-9) + 1e-12
    return _segments_clear(a, b, walls, clearance, cull)
