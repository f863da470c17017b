"""`Map`: one static 2-D map — free space, walls, obstacles, occupancy grid, sampling and paths.

A map is the walkable region ``free`` (a shapely Polygon or MultiPolygon); its boundary is the
walls, and everything inside ``bounds`` that is not free is occupied. A `Map` is immutable: derived
data (wall segments, obstacles, occupancy and clearance grids, path graphs) is computed on first
use and cached.

Exact queries (``distance_to_walls``, ``is_free``, ``segment_is_free``) work on the wall segments
with the compiled kernels of `marl_evo.maps.kernels`. Grid queries (``sample_free``'s proposals, ``shortest_path``,
``is_connected``, ``longest_shortest_path``) work on a grid of ``grid_resolution`` metres (0.1 m
unless the map is very large): a cell counts as free with clearance c when its centre lies in the
free space eroded by c (`Map.eroded`, rasterised by an even-odd scanline fill), that is when the
centre is at least c from every wall (conservative by at most 0.2 % of c next to convex corners).
Paths are 8-connected Dijkstra over those cells (no corner cutting), then string-pulled with exact
segment checks.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, box
from shapely.geometry.base import BaseGeometry

from marl_evo.maps.kernels import nearest_segment_distance, segments_clear

_MAX_GRID_CELLS_PER_SIDE = 1024
_ARC_SEGMENTS = 16  # segments per quarter circle in erosions
_ARC_COS = math.cos(
    math.pi / (4 * _ARC_SEGMENTS)
)  # chord-to-arc ratio: eroding by c / cos stays conservative


_PROPOSAL_STEP = 0.05
"""Clearances of sampling proposals are rounded down to this step [m]."""

def _ring_edges(coords: np.ndarray) -> np.ndarray:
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


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


# ---------------------------------------------------------------------------------------------
# Map
# ---------------------------------------------------------------------------------------------


class Map:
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
        paths = tuple(_readonly(np.array(p, dtype=np.float64).reshape(-1, 2)) for p in corridor_paths)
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
            walls = _readonly(np.zeros((0, 4)))
            self._cache["walls"] = walls
        if walls is None:
            edges = []
            for poly in polygons_of(self._free):
                for ring in (poly.exterior, *poly.interiors):
                    edges.append(_ring_edges(np.asarray(ring.coords)))
            walls = np.concatenate(edges, axis=0) if edges else np.zeros((0, 4))
            walls = _readonly(np.ascontiguousarray(walls, dtype=np.float64))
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

    @property
    def grid_resolution(self) -> float:
        """Cell side [m] of the grid that sampling and path search use (0.1 m, coarser for huge maps)."""
        x0, y0, x1, y1 = self._bounds
        return max(0.1, max(x1 - x0, y1 - y0) / _MAX_GRID_CELLS_PER_SIDE)

    def occupancy(self, resolution: float = 0.1) -> tuple[np.ndarray, tuple[float, float]]:
        """(grid bool [H, W], (x0, y0)): True where the cell centre is not in free space.

        Cell (i, j) covers x in [x0 + j*res, x0 + (j+1)*res) and y in [y0 + i*res, y0 + (i+1)*res).
        """
        if not (resolution > 0.0 and math.isfinite(resolution)):
            raise ValueError(f"occupancy resolution = {resolution!r}: expected a positive number")
        key = ("occupancy", float(resolution))
        hit = self._cache.get(key)
        if hit is None:
            inside = self._rasterise(self.walls, float(resolution))
            hit = (_readonly(~inside), (self._bounds[0], self._bounds[1]))
            self._cache[key] = hit
        return hit

    def _grid_shape(self, res: float) -> tuple[int, int]:
        x0, y0, x1, y1 = self._bounds
        return math.ceil((y1 - y0) / res - 1e-9), math.ceil((x1 - x0) / res - 1e-9)

    def _rasterise(self, edges: np.ndarray, res: float) -> np.ndarray:
        """bool [H, W]: cell centres inside the closed rings ``edges`` [K, 4] (even-odd scanline fill)."""
        x0, y0 = self._bounds[0], self._bounds[1]
        height, width = self._grid_shape(res)
        ya, yb = edges[:, 1], edges[:, 3]
        lo, hi = np.minimum(ya, yb), np.maximum(ya, yb)
        # rows whose centre y_c satisfies lo <= y_c < hi (half-open, so shared vertices count once)
        r0 = np.clip(np.ceil((lo - y0) / res - 0.5), 0, height).astype(np.int64)
        r1 = np.clip(np.ceil((hi - y0) / res - 0.5), 0, height).astype(np.int64)
        counts = np.maximum(r1 - r0, 0)
        total = int(counts.sum())
        diff = np.zeros((height, width + 1), dtype=np.uint8)  # crossings mod 256: parity survives
        if total:
            edge_idx = np.repeat(np.arange(len(edges)), counts)
            offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
            rows = r0[edge_idx] + offsets
            yc = y0 + (rows + 0.5) * res
            e = edges[edge_idx]
            t = (yc - e[:, 1]) / (e[:, 3] - e[:, 1])
            xc = e[:, 0] + t * (e[:, 2] - e[:, 0])
            cols = np.clip(np.floor((xc - x0) / res - 0.5).astype(np.int64) + 1, 0, width)
            np.add.at(diff, (rows, cols), 1)
        return (np.cumsum(diff[:, :width], axis=1, dtype=np.uint8) & 1).astype(bool)

    def _rasterise_geometry(self, geom: BaseGeometry, res: float) -> np.ndarray:
        edges = []
        for poly in polygons_of(geom):
            for ring in (poly.exterior, *poly.interiors):
                xy = np.asarray(ring.coords)[:, :2]
                edges.append(np.concatenate([xy[:-1], xy[1:]], axis=1))
        if not edges:
            return np.zeros(self._grid_shape(res), dtype=bool)
        return self._rasterise(np.concatenate(edges, axis=0), res)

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

    def grid_geometry(self) -> dict[str, Any]:
        """The working grid: resolution, origin and shape."""
        grid = self._cache.get("grid")
        if grid is None:
            res = self.grid_resolution
            grid = {"res": res, "origin": (self._bounds[0], self._bounds[1]), "shape": self._grid_shape(res)}
            self._cache["grid"] = grid
        return grid

    def cell_centres(self, cells: np.ndarray) -> np.ndarray:
        """Centres [n, 2] of grid cells given as (row, col) pairs [n, 2] of the working grid."""
        g = self.grid_geometry()
        cells = np.asarray(cells).reshape(-1, 2)
        x0, y0 = g["origin"]
        return np.stack([x0 + (cells[:, 1] + 0.5) * g["res"], y0 + (cells[:, 0] + 0.5) * g["res"]], axis=1)

    def point_cells(self, points: np.ndarray) -> np.ndarray:
        """The (row, column) grid cells [N, 2] that hold ``points`` [N, 2] (clipped to the grid)."""
        g = self.grid_geometry()
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        x0, y0 = g["origin"]
        h, w = g["shape"]
        rows = np.clip(np.floor((p[:, 1] - y0) / g["res"]).astype(np.int64), 0, h - 1)
        cols = np.clip(np.floor((p[:, 0] - x0) / g["res"]).astype(np.int64), 0, w - 1)
        return np.stack([rows, cols], axis=1)

    def clearance_mask(self, clearance: float) -> np.ndarray:
        """bool [H, W] on the working grid: the cell centre is free and ``clearance`` from every wall."""
        key = ("mask", round(float(clearance), 9))
        mask = self._cache.get(key)
        if mask is None:
            g = self.grid_geometry()
            if clearance <= 0.0:
                mask = _readonly(~self.occupancy(g["res"])[0])
            else:
                mask = _readonly(self._rasterise_geometry(self.eroded(clearance), g["res"]))
            self._cache[key] = mask
        return mask

    def _components(self, clearance: float) -> tuple[np.ndarray, int]:
        key = ("labels", round(float(clearance), 9))
        hit = self._cache.get(key)
        if hit is None:
            from scipy import ndimage

            labels, count = ndimage.label(self.clearance_mask(clearance))  # 4-connected
            hit = (_readonly(labels), int(count))
            self._cache[key] = hit
        return hit

    def is_connected(self, clearance: float) -> bool:
        """All grid cells free with ``clearance`` form one 4-connected component (and there are some)."""
        return self._components(clearance)[1] == 1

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
            cells = _readonly(np.stack([x0 + cells[:, 1] * res, y0 + cells[:, 0] * res], axis=1))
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

    # --- paths -------------------------------------------------------------------------------

    def _graph(self, clearance: float) -> dict[str, Any]:
        key = ("graph", round(float(clearance), 9))
        graph = self._cache.get(key)
        if graph is None:
            from scipy import sparse

            mask = self.clearance_mask(clearance)
            h, w = mask.shape
            index = np.full((h, w), -1, dtype=np.int64)
            cells = np.argwhere(mask)
            index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
            res = self.grid_geometry()["res"]
            us, vs, ws = [], [], []

            def link(a_sl, b_sl, extra, cost):
                both = mask[a_sl] & mask[b_sl]
                for e in extra:
                    both &= e
                us.append(index[a_sl][both])
                vs.append(index[b_sl][both])
                ws.append(np.full(int(both.sum()), cost))

            link((slice(None), slice(0, w - 1)), (slice(None), slice(1, w)), [], res)
            link((slice(0, h - 1), slice(None)), (slice(1, h), slice(None)), [], res)
            diag = res * math.sqrt(2.0)
            # diagonal moves only where both side cells are free too (no corner cutting)
            link(
                (slice(0, h - 1), slice(0, w - 1)),
                (slice(1, h), slice(1, w)),
                [mask[0 : h - 1, 1:w], mask[1:h, 0 : w - 1]],
                diag,
            )
            link(
                (slice(0, h - 1), slice(1, w)),
                (slice(1, h), slice(0, w - 1)),
                [mask[0 : h - 1, 0 : w - 1], mask[1:h, 1:w]],
                diag,
            )
            u = np.concatenate(us)
            v = np.concatenate(vs)
            wt = np.concatenate(ws)
            m = len(cells)
            csr = sparse.csr_matrix(
                (np.concatenate([wt, wt]), (np.concatenate([u, v]), np.concatenate([v, u]))), shape=(m, m)
            )
            graph = {"csr": csr, "index": index, "cells": cells}
            self._cache[key] = graph
        return graph

    def _snap(self, point: np.ndarray, clearance: float) -> int | None:
        """Graph node of the nearest cell (free with clearance) to a point, within a few cells."""
        graph = self._graph(clearance)
        res = self.grid_geometry()["res"]
        h, w = graph["index"].shape
        r, c = self.point_cells(point)[0]
        reach = 3
        r0, r1 = max(0, r - reach), min(h, r + reach + 1)
        c0, c1 = max(0, c - reach), min(w, c + reach + 1)
        window = graph["index"][r0:r1, c0:c1]
        cand = np.argwhere(window >= 0)
        if len(cand) == 0:
            return None
        cells = cand + np.array([r0, c0])
        centres = self.cell_centres(cells)
        d = np.hypot(centres[:, 0] - point[0], centres[:, 1] - point[1])
        order = np.argsort(d, kind="stable")
        segs_ok = self.segment_is_free(
            np.repeat(point[None], len(order), 0), centres[order], clearance * 0.999
        )
        for k, ok in zip(order, segs_ok):
            if ok or d[k] <= 1e-12:
                return int(window[cand[k, 0], cand[k, 1]])
        if d[order[0]] <= 1.5 * res:
            return int(window[cand[order[0], 0], cand[order[0], 1]])
        return None

    def _grid_path(self, src: int, dst: int, clearance: float) -> np.ndarray | None:
        from scipy.sparse import csgraph

        graph = self._graph(clearance)
        if src == dst:
            return self.cell_centres(graph["cells"][[src]])
        dist, pred = csgraph.dijkstra(graph["csr"], directed=True, indices=src, return_predecessors=True)
        if not np.isfinite(dist[dst]):
            return None
        nodes = [dst]
        while nodes[-1] != src:
            nodes.append(int(pred[nodes[-1]]))
        nodes.reverse()
        return self.cell_centres(graph["cells"][nodes])

    def _smooth(self, path: np.ndarray, clearance: float) -> np.ndarray:
        """Drop collinear grid vertices, then pull the string: keep the farthest vertex in free sight."""
        if len(path) > 2:
            step = np.diff(path, axis=0)
            turn = np.abs(step[1:, 0] * step[:-1, 1] - step[1:, 1] * step[:-1, 0]) > 1e-12
            path = np.concatenate([path[:1], path[1:-1][turn], path[-1:]])
        out = [path[0]]
        i = 0
        while i < len(path) - 1:
            rest = path[i + 1 :]
            ok = self.segment_is_free(np.repeat(path[i][None], len(rest), 0), rest, clearance * 0.999)
            ahead = np.flatnonzero(ok)
            j = i + 1 + (int(ahead[-1]) if len(ahead) else 0)
            out.append(path[j])
            i = j
        return np.asarray(out)

    def shortest_path(self, a: np.ndarray, b: np.ndarray, clearance: float = 0.0) -> np.ndarray | None:
        """A short path [P, 2] from a to b keeping ``clearance`` from the walls, or None if there is none.

        8-connected Dijkstra over the grid cells free with the clearance, then string-pulled with exact
        segment checks. a and b must themselves be free with the clearance (else None). The first
        point is a and the last is b.
        """
        a = np.asarray(a, dtype=np.float64).reshape(2)
        b = np.asarray(b, dtype=np.float64).reshape(2)
        if not self.is_free(np.stack([a, b]), clearance).all():
            return None
        if self.segment_is_free(a, b, clearance):
            return np.stack([a, b])
        src, dst = self._snap(a, clearance), self._snap(b, clearance)
        if src is None or dst is None:
            return None
        labels, _ = self._components(clearance)
        cells = self._graph(clearance)["cells"]
        if labels[tuple(cells[src])] != labels[tuple(cells[dst])]:
            return None
        grid_path = self._grid_path(src, dst, clearance)
        if grid_path is None:
            return None
        return self._smooth(np.concatenate([a[None], grid_path, b[None]]), clearance)

    def shortest_path_length(self, a: np.ndarray, b: np.ndarray, clearance: float = 0.0) -> float:
        """Length [m] of ``shortest_path(a, b, clearance)``; inf where there is none."""
        path = self.shortest_path(a, b, clearance)
        if path is None:
            return math.inf
        return float(np.hypot(*np.diff(path, axis=0).T).sum())

    def longest_shortest_path(self, clearance: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(start [2], goal [2], length): two far-apart points of the largest region free with clearance.

        Two Dijkstra sweeps on the grid (farthest cell from a central cell, then the farthest from
        that); the length is that of ``shortest_path(start, goal, clearance)``.
        """
        key = ("longest", round(float(clearance), 9))
        hit = self._cache.get(key)
        if hit is None:
            from scipy.sparse import csgraph

            labels, count = self._components(clearance)
            if count == 0:
                raise ValueError(f"longest_shortest_path: no free space with clearance {clearance} m")
            graph = self._graph(clearance)
            cells = graph["cells"]
            node_labels = labels[cells[:, 0], cells[:, 1]]
            biggest = np.bincount(node_labels).argmax()
            members = np.flatnonzero(node_labels == biggest)
            seed = members[len(members) // 2]
            d = csgraph.dijkstra(graph["csr"], directed=True, indices=seed)
            u = int(np.argmax(np.where(np.isfinite(d), d, -1.0)))
            d = csgraph.dijkstra(graph["csr"], directed=True, indices=u)
            v = int(np.argmax(np.where(np.isfinite(d), d, -1.0)))
            start, goal = self.cell_centres(cells[[u, v]])
            length = self.shortest_path_length(start, goal, clearance)
            hit = (_readonly(start.copy()), _readonly(goal.copy()), float(length))
            self._cache[key] = hit
        start, goal, length = hit
        return start.copy(), goal.copy(), length


def _rebuild_map(free: BaseGeometry, family: str, kwargs: dict[str, Any]) -> Map:
    return Map(free, family, **kwargs)
