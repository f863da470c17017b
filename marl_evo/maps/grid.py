"""The map's working grid: occupancy, cells free with a clearance, connectivity.

A cell counts as free with clearance c when its centre lies in the free space eroded by c (`Map.eroded`,
rasterised by an even-odd scanline fill), that is when the centre is at least c from every wall
(conservative by at most 0.2 % of c next to convex corners). `GridQueries` is the part of `Map` that
works on the grid; it reads the map's bounds, walls, erosions and cache.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from shapely.geometry.base import BaseGeometry

from marl_evo.maps.shapes import polygons_of, readonly

__all__ = ["GridQueries"]

_MAX_GRID_CELLS_PER_SIDE = 1024


class GridQueries:
    """Grid queries of a `Map` (a mixin: the map supplies ``_bounds``, ``walls``, ``eroded`` and ``_cache``)."""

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
            hit = (readonly(~inside), (self._bounds[0], self._bounds[1]))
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
                mask = readonly(~self.occupancy(g["res"])[0])
            else:
                mask = readonly(self._rasterise_geometry(self.eroded(clearance), g["res"]))
            self._cache[key] = mask
        return mask

    def _components(self, clearance: float) -> tuple[np.ndarray, int]:
        key = ("labels", round(float(clearance), 9))
        hit = self._cache.get(key)
        if hit is None:
            from scipy import ndimage

            labels, count = ndimage.label(self.clearance_mask(clearance))  # 4-connected
            hit = (readonly(labels), int(count))
            self._cache[key] = hit
        return hit

    def is_connected(self, clearance: float) -> bool:
        """All grid cells free with ``clearance`` form one 4-connected component (and there are some)."""
        return self._components(clearance)[1] == 1
