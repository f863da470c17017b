"""`Map`: one static 2-D map — free space, walls, obstacles, exact queries and sampling.

A map is the walkable region ``free`` (a shapely Polygon or MultiPolygon); its boundary is the
walls, and everything inside ``bounds`` that is not free is occupied. A `Map` is immutable: derived
data (wall segments, obstacles, occupancy and clearance grids, path graphs) is computed on first
use and cached.

Exact queries (``distance_to_walls``, ``is_free``, ``segment_is_free``) work on the wall segments
with the compiled kernels of `marl_evo.maps.kernels`. Grid queries (``occupancy``, ``clearance_mask``,
``is_connected``; `marl_evo.maps.grid`) work on a grid of ``grid_resolution`` metres (0.1 m unless
the map is very large), as do ``sample_free``'s proposals; paths (``shortest_path``,
``longest_shortest_path``; `marl_evo.maps.paths`) are 8-connected Dijkstra over the grid cells free
with a clearance, then string-pulled with exact segment checks. The grid and path parts are the
mixins `GridQueries` and `PathQueries`, each in its own module.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, box
from shapely.geometry.base import BaseGeometry

from marl_evo.maps.grid import GridQueries
from marl_evo.maps.kernels import nearest_segment_distance, segments_clear
from marl_evo.maps.paths import PathQueries
from marl_evo.maps.shapes import polygons_of, readonly, ring_edges

_ARC_SEGMENTS = 16  # segments per quarter circle in erosions
_ARC_COS = math.cos(
    math.pi / (4 * _ARC_SEGMENTS)
)  # chord-to-arc ratio: eroding by c / cos stays conservative


_PROPOSAL_STEP = 0.05
"""Clearances of sampling proposals are rounded down to this step [m]."""

# ---------------------------------------------------------------------------------------------
# Map
# ---------------------------------------------------------------------------------------------


class Map(GridQueries, PathQueries):
    """One static map: free space, its walls, the obstacles, grids, sampling and shortest paths.

    Parameters
    ----------
    free:
        The walkable region (Polygon or MultiPolygon, valid, non-empty). Its boundary is the walls.
    family:
        The map family that built it (``"rooms"``, ``"empty"``, ...).
    rooms, corridors, corridor_paths, corridor_widths:
        The rooms family's parts: room rectangles, corridor polygons, each corridor's centre
        polyline [P, 2] and its width [m]. Empty for the other families.
    margin:
        Width [m] of the occupied border around the free space inside ``bounds``.
    walled:
        False for an open plane without walls (the "open" family): ``free`` is then only the region
        where starts, goals and paths are drawn, agents may walk beyond it, and ``walls`` is empty.
    """

    __slots__ = (
        "_bounds",
        "_cache",
        "_corridor_paths",
        "_corridor_widths",
        "_corridors",
        "_family",
        "_free",
        "_margin",
        "_rooms",
        "_walled",
    )

    def __init__(
        self,
        free: BaseGeometry,
        family: str,
        *,
        rooms: tuple[Polygon, ...] | list[Polygon] = (),
        corridors: tuple[Polygon, ...] | list[Polygon] = (),
        corridor_paths: tuple[np.ndarray, ...] | list[np.ndarray] = (),
        corridor_widths: tuple[float, ...] | list[float] = (),
        margin: float = 1.0,
        walled: bool = True,
    ) -> None:
        if not isinstance(free, (Polygon, MultiPolygon)):
            raise ValueError(f"Map.free must be a Polygon or MultiPolygon, got {type(free).__name__}")  # noqa: TRY004
        if free.is_empty:
            raise ValueError("Map.free is empty")
        if not free.is_valid:
            raise ValueError(f"Map.free is not a valid geometry: {shapely.is_valid_reason(free)}")
        if free.area <= 0.0:
            raise ValueError("Map.free is empty (zero area)")
        if not (margin > 0.0 and math.isfinite(margin)):
            raise ValueError(f"Map margin = {margin!r}: expected a positive number")
        if len(corridor_paths) != len(corridors) or len(corridor_widths) != len(corridors):
            raise ValueError("Map: corridors, corridor_paths and corridor_widths must have the same length")
        paths = tuple(readonly(np.array(p, dtype=np.float64).reshape(-1, 2)) for p in corridor_paths)
        set_ = object.__setattr__
        set_(self, "_free", free)
        set_(self, "_family", str(family))
        set_(self, "_rooms", tuple(rooms))
        set_(self, "_corridors", tuple(corridors))
        set_(self, "_corridor_paths", paths)
        set_(self, "_corridor_widths", tuple(float(w) for w in corridor_widths))
        set_(self, "_margin", float(margin))
        set_(self, "_walled", bool(walled))
        x0, y0, x1, y1 = free.bounds
        set_(self, "_bounds", (x0 - margin, y0 - margin, x1 + margin, y1 + margin))
        set_(self, "_cache", {})
        shapely.prepare(free)

    # --- immutability and pickling ---------------------------------------------------------

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"Map is immutable (cannot set {name!r})")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"Map is immutable (cannot delete {name!r})")

    def __reduce__(self):
        kwargs = {
            "rooms": self._rooms,
            "corridors": self._corridors,
            "corridor_paths": self._corridor_paths,
            "corridor_widths": self._corridor_widths,
            "margin": self._margin,
            "walled": self._walled,
        }
        return (_rebuild_map, (self._free, self._family, kwargs))

    def __repr__(self) -> str:
        x0, y0, x1, y1 = self._bounds
        return (
            f"Map(family={self._family!r}, rooms={len(self._rooms)}, corridors={len(self._corridors)}, "
            f"walls={len(self.walls)}, bounds=({x0:.1f}, {y0:.1f}, {x1:.1f}, {y1:.1f}))"
        )

    # --- the geometry as built ---------------------------------------------------------------

    @property
    def free(self) -> BaseGeometry:
        """The walkable region (shapely Polygon or MultiPolygon)."""
        return self._free

    @property
    def family(self) -> str:
        return self._family

    @property
    def rooms(self) -> tuple[Polygon, ...]:
        """Room rectangles (rooms family; empty elsewhere)."""
        return self._rooms

    @property
    def corridors(self) -> tuple[Polygon, ...]:
        """Corridor polygons (rooms family; empty elsewhere)."""
        return self._corridors

    @property
    def corridor_paths(self) -> tuple[np.ndarray, ...]:
        """Each corridor's centre polyline [P, 2], from just inside one room to just inside the other."""
        return self._corridor_paths

    @property
    def corridor_widths(self) -> tuple[float, ...]:
        """Each corridor's width [m]."""
        return self._corridor_widths

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax): the free space's bounding box plus the wall margin."""
        return self._bounds

    @property
    def walled(self) -> bool:
        """False for an open plane: no walls, ``free`` is where things are drawn."""
        return self._walled

    @property
    def area(self) -> float:
        """Area of the free space [m^2]."""
        return float(self._free.area)

    # --- walls and obstacles -----------------------------------------------------------------

    @property
    def walls(self) -> np.ndarray:
        """Wall segments [K, 4] (x1, y1, x2, y2): every boundary edge of ``free``, collinear edges merged."""
        walls = self._cache.get("walls")
        if walls is None and not self._walled:
            walls = readonly(np.zeros((0, 4)))
            self._cache["walls"] = walls
        if walls is None:
            edges = []
            for poly in polygons_of(self._free):
                for ring in (poly.exterior, *poly.interiors):
                    edges.append(ring_edges(np.asarray(ring.coords)))
            walls = np.concatenate(edges, axis=0) if edges else np.zeros((0, 4))
            walls = readonly(np.ascontiguousarray(walls, dtype=np.float64))
            self._cache["walls"] = walls
        return walls

    @property
    def obstacles(self) -> tuple[Polygon, ...]:
        """The occupied regions inside ``bounds`` (the bounds box minus free space), as polygons."""
        obstacles = self._cache.get("obstacles")
        if obstacles is None:
            rest = box(*self._bounds).difference(self._free)
            obstacles = tuple(p for p in polygons_of(rest) if p.area > 0.0) if self._walled else ()
            self._cache["obstacles"] = obstacles
        return obstacles

    # --- exact queries -----------------------------------------------------------------------

    def distance_to_walls(self, points: np.ndarray) -> np.ndarray:
        """Exact distance [n] from each point [n, 2] to the nearest wall segment."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        walls = self.walls
        if len(walls) == 0:
            return np.full(len(p), np.inf)
        return nearest_segment_distance(p, np.ascontiguousarray(walls, dtype=np.float64))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """bool [n]: the point lies in the interior of free space."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return np.asarray(shapely.contains_xy(self._free, p[:, 0], p[:, 1]), dtype=bool)

    def is_free(self, points: np.ndarray, clearance: float = 0.0) -> np.ndarray:
        """bool [n]: inside free space and at least ``clearance`` from every wall (exact)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        ok = self.contains(p)
        if clearance > 0.0 and ok.any():
            idx = np.flatnonzero(ok)
            ok[idx] = self.distance_to_walls(p[idx]) >= clearance
        return ok

    def segment_is_free(self, a: np.ndarray, b: np.ndarray, clearance: float = 0.0) -> bool | np.ndarray:
        """A straight walk from a to b stays in free space with ``clearance`` from every wall (exact).

        ``a`` and ``b`` are points [2] (returns a bool) or arrays [m, 2] (returns bool [m]).
        With clearance 0 the segment may not touch a wall.
        """
        a_arr = np.asarray(a, dtype=np.float64)
        single = a_arr.ndim == 1
        a2 = a_arr.reshape(-1, 2)
        b2 = np.asarray(b, dtype=np.float64).reshape(-1, 2)
        if len(a2) != len(b2):
            raise ValueError(f"segment_is_free: a has {len(a2)} points, b has {len(b2)}")
        ok = self.contains(a2)
        if ok.any():
            idx = np.flatnonzero(ok)
            ok[idx] = segments_clear(a2[idx], b2[idx], self.walls, clearance)
        return bool(ok[0]) if single else ok

    # --- grids -------------------------------------------------------------------------------

    def eroded(self, clearance: float) -> BaseGeometry:
        """Where a disc of radius ``clearance`` fits: free space eroded by the clearance (conservative).

        The arcs of the erosion are polygons that circumscribe the true arcs, so every point of the
        result is at least ``clearance`` from every wall (and misses at most 0.2 % of it near corners).
        """
        key = ("eroded", round(float(clearance), 9))
        geom = self._cache.get(key)
        if geom is None:
            if clearance <= 0.0:
                geom = self._free
            else:
                geom = self._free.buffer(-clearance / _ARC_COS, quad_segs=_ARC_SEGMENTS)
            self._cache[key] = geom
        return geom

    # --- sampling ----------------------------------------------------------------------------

    def sample_free(self, rng: np.random.Generator, n: int, clearance: float = 0.0) -> np.ndarray:
        """n points [n, 2] uniform over the free space that keeps ``clearance`` from every wall.

        Proposals come uniformly from the grid cells that can hold such a point and are then checked
        exactly, so the result is exactly uniform over that region. Draws only from ``rng``.
        Raises ValueError if the region is empty.
        """
        if not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"sample_free: n = {n!r}: expected a non-negative integer")
        n = int(n)
        if n == 0:
            return np.zeros((0, 2))
        g = self.grid_geometry()
        res = g["res"]
        # proposals for the clearance rounded down to a 5 cm step: a superset of the exact region (the
        # exact check below keeps the sampling exact), and a bounded cache for continuous clearances
        coarse = math.floor(round(float(clearance) / _PROPOSAL_STEP, 6)) * _PROPOSAL_STEP
        key = ("proposal_cells", round(coarse, 9))
        cells = self._cache.get(key)
        if cells is None:
            # every point with the clearance lies in a cell whose centre is within half a cell
            # diagonal of the eroded region: propose from those cells
            slack = 0.5 * math.sqrt(2.0) * res + 0.01
            reach = self._free.buffer(slack - coarse, quad_segs=_ARC_SEGMENTS)
            cells = np.argwhere(self._rasterise_geometry(reach, res))
            x0, y0 = g["origin"]
            cells = readonly(np.stack([x0 + cells[:, 1] * res, y0 + cells[:, 0] * res], axis=1))
            self._cache[key] = cells
        if len(cells) == 0:
            raise ValueError(
                f"sample_free: no free space keeps clearance {clearance} m from the walls in this {self._family} map"
            )
        out = np.empty((n, 2))
        filled = 0
        proposed = 0
        budget = 200 * n + 20_000
        while filled < n:
            if proposed >= budget:
                if filled == 0:
                    raise ValueError(
                        f"sample_free: found no point with clearance {clearance} m in {proposed} proposals "
                        f"in this {self._family} map"
                    )
                budget += 200 * n + 20_000  # some space exists: keep going
            m = max(64, 2 * (n - filled))
            pick = rng.integers(0, len(cells), size=m)
            pts = cells[pick] + rng.random((m, 2)) * res
            proposed += m
            good = pts[self.is_free(pts, clearance)]
            take = min(len(good), n - filled)
            out[filled : filled + take] = good[:take]
            filled += take
        return out

def _rebuild_map(free: BaseGeometry, family: str, kwargs: dict[str, Any]) -> Map:
    return Map(free, family, **kwargs)
