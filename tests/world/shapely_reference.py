"""Reference lidar built on shapely, beam by beam (slow; for tests only).

Walls: each beam is a ``LineString`` from the origin to max_range, intersected with the walls as one
``MultiLineString``; the range is the distance from the origin to the intersection (a beam running
along a wall hits its nearer end). Discs: shapely has no exact circles (``buffer`` is a polygon), so
a disc is hit where the beam's line passes within r of its centre, using shapely's own ``project``
and ``distance``: hit = projection - sqrt(r^2 - distance^2). An origin inside or on another
present disc reads 0 on every beam, as in ``geometry.lidar_scan``.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, Point

from marl_evo.world.geometry import beam_directions

__all__ = ["lidar_scan_shapely"]


def lidar_scan_shapely(origin, heading: float, walls, circ_pos, circ_radius, n_beams: int,
                       max_range: float) -> np.ndarray:
    """One scanner: origin [2], heading, walls [K, 4] (valid rows only), the other agents' discs
    circ_pos [M, 2], circ_radius [M] (the scanner's own and absent discs already removed).
    Returns ranges [B]."""
    o = Point(float(origin[0]), float(origin[1]))
    ox, oy = float(origin[0]), float(origin[1])
    circ_pos = np.asarray(circ_pos, dtype=np.float64).reshape(-1, 2)
    circ_radius = np.asarray(circ_radius, dtype=np.float64).reshape(-1)
    centres = [Point(float(x), float(y)) for x, y in circ_pos]
    if any(o.distance(c) <= r for c, r in zip(centres, circ_radius)):
        return np.zeros(n_beams)
    dirs = beam_directions(heading, n_beams)
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    wall_geom = MultiLineString([[(x1, y1), (x2, y2)] for x1, y1, x2, y2 in walls]) if len(walls) else None
    ext = max_range + (float(circ_radius.max()) if len(circ_radius) else 0.0) + 1.0
    out = np.full(n_beams, float(max_range))
    beams = [LineString([(ox, oy), (ox + max_range * dx, oy + max_range * dy)]) for dx, dy in dirs]
    if wall_geom is not None:
        hits = shapely.intersection(np.array(beams, dtype=object), wall_geom)
        for b, h in enumerate(hits):
            if not h.is_empty:
                out[b] = min(out[b], o.distance(h))
    for b, (dx, dy) in enumerate(dirs):
        # the beam's supporting line, long enough that projections of relevant centres are not clamped
        line = LineString([(ox - ext * dx, oy - ext * dy), (ox + ext * dx, oy + ext * dy)])
        for c, r in zip(centres, circ_radius):
            perp = line.distance(c)
            if perp > r:
                continue
            tp = line.project(c) - ext
            if tp <= 0.0:
                continue
            t = tp - math.sqrt(r * r - perp * perp)
            if 0.0 <= t < out[b]:
                out[b] = t
    return out
