"""Small shapely and numpy helpers the map modules share: a ring's edges, a geometry's polygons, read-only
arrays."""

from __future__ import annotations

import numpy as np
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

__all__ = ["polygons_of", "readonly", "ring_edges"]


def ring_edges(coords: np.ndarray) -> np.ndarray:
    """Edges [k, 4] of a closed ring with repeated and collinear vertices merged away."""
    pts = np.asarray(coords, dtype=np.float64)[:, :2]
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    keep = np.ones(len(pts), dtype=bool)
    while True:
        p = pts[keep]
        if len(p) < 3:
            break
        nxt = np.roll(p, -1, axis=0)
        step = nxt - p
        length = np.hypot(step[:, 0], step[:, 1])
        dup = length <= 1e-7
        if dup.any():  # drop repeated (or sub-micrometre apart) vertices first
            idx = np.flatnonzero(keep)
            keep[idx[dup]] = False
            continue
        prev = np.roll(p, 1, axis=0)
        u = p - prev
        v = nxt - p
        lu = np.hypot(u[:, 0], u[:, 1])
        lv = np.hypot(v[:, 0], v[:, 1])
        sin = (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]) / (lu * lv)
        cos = (u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]) / (lu * lv)
        straight = (np.abs(sin) < 1e-9) & (cos > 0.0)
        if not straight.any() or straight.all():
            break
        # removing every straight vertex at once keeps the corners: their neighbours move along
        # the same lines
        keep[np.flatnonzero(keep)[straight]] = False
    p = pts[keep]
    if len(p) < 2:
        return np.zeros((0, 4))
    return np.concatenate([p, np.roll(p, -1, axis=0)], axis=1)


def polygons_of(geom: BaseGeometry) -> list[Polygon]:
    """The polygons of a shapely geometry (a Polygon, a MultiPolygon or a collection), in order."""
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    if hasattr(geom, "geoms"):
        out: list[Polygon] = []
        for g in geom.geoms:
            out.extend(polygons_of(g))
        return out
    return []


def readonly(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (cached map data is shared)."""
    array.flags.writeable = False
    return array
