"""Paths on a map: 8-connected Dijkstra over the grid cells free with a clearance (no corner cutting),
then string-pulled with exact segment checks; the longest of the shortest paths. `PathQueries` is the
part of `Map` that searches; `pull_string` is the one string-pulling routine (the global planner's
tightening uses it too).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from marl_evo.maps.shapes import readonly

__all__ = ["PathQueries", "pull_string"]


def pull_string(world: Any, points: np.ndarray, clearance: float) -> np.ndarray:
    """The polyline ``points`` [K, 2] with the string pulled: from each kept point, jump to the farthest
    later point in free sight with the clearance (exact segment checks on ``world``, a `Map`, at 0.999 of
    the clearance); the ends are kept."""
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        rest = points[i + 1 :]
        ok = world.segment_is_free(np.repeat(points[i][None], len(rest), 0), rest, clearance * 0.999)
        ahead = np.flatnonzero(ok)
        i = i + 1 + (int(ahead[-1]) if len(ahead) else 0)
        out.append(points[i])
    return np.asarray(out)


class PathQueries:
    """Path queries of a `Map` (a mixin: the map supplies ``clearance_mask``, the grid, ``segment_is_free``
    and ``_cache``)."""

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
        """Drop collinear grid vertices, then pull the string (`pull_string`)."""
        if len(path) > 2:
            step = np.diff(path, axis=0)
            turn = np.abs(step[1:, 0] * step[:-1, 1] - step[1:, 1] * step[:-1, 0]) > 1e-12
            path = np.concatenate([path[:1], path[1:-1][turn], path[-1:]])
        return pull_string(self, path, clearance)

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
            hit = (readonly(start.copy()), readonly(goal.copy()), float(length))
            self._cache[key] = hit
        start, goal, length = hit
        return start.copy(), goal.copy(), length
