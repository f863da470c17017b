"""Can the robot reach its goal around the walls and the agents that stand still?

A benchmark episode whose goal is closed off measures nothing, so a scenario with standing agents
(the static controller, or walkers that found no room to walk) is accepted only if the robot's disc
can get from its start to its goal on the map's working grid: cells whose centre keeps the robot's
radius from every wall and is farther than (robot radius + agent radius) from every standing agent.
Most standing agents split nothing, which a look at a small window around each shows; the whole grid
is labelled only when a window cannot tell.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from marl_evo.maps import Map

DISC_MARGIN = 0.01
"""Extra distance [m] to a standing agent, against the grid path cutting a disc between cell centres."""


def robot_can_reach(
    world_map: Map,
    start: np.ndarray,
    goal: np.ndarray,
    robot_radius: float,
    standing: np.ndarray,
    standing_radii: np.ndarray,
) -> bool:
    """Whether a disc of ``robot_radius`` can move from ``start`` to ``goal`` without touching a wall or
    a standing disc (centres ``standing`` [k, 2], radii ``standing_radii`` [k])."""
    standing = np.asarray(standing, dtype=np.float64).reshape(-1, 2)
    reach = np.asarray(standing_radii, dtype=np.float64) + robot_radius + DISC_MARGIN
    if len(standing) == 0:
        return True
    from scipy import ndimage

    free = world_map.clearance_mask(robot_radius).copy()
    if _cut_nothing(world_map, free, standing, reach):
        return True
    cells = world_map.point_cells(np.stack([start, goal]))
    labels, _ = ndimage.label(_robot_free_cells(world_map, robot_radius, standing, reach))
    a, b = labels[cells[0, 0], cells[0, 1]], labels[cells[1, 0], cells[1, 1]]
    return bool(a > 0 and a == b)


def robot_path(
    world_map: Map,
    start: np.ndarray,
    goal: np.ndarray,
    robot_radius: float,
    standing: np.ndarray,
    standing_radii: np.ndarray,
) -> np.ndarray | None:
    """Cell centres [k, 2] of a shortest 4-connected grid path of the robot's disc from ``start`` to
    ``goal`` around the walls and the standing discs; None when there is none. A disc kept farther than
    (its radius + the robot's) from every point of it cannot close the way."""
    standing = np.asarray(standing, dtype=np.float64).reshape(-1, 2)
    reach = np.asarray(standing_radii, dtype=np.float64) + robot_radius + DISC_MARGIN
    free = _robot_free_cells(world_map, robot_radius, standing, reach)
    (sr, sc), (gr, gc) = world_map.point_cells(np.stack([start, goal]))
    cells = _grid_bfs_path(free, sr, sc, gr, gc)
    return None if len(cells) == 0 else world_map.cell_centres(cells)


@njit(cache=True)
def _grid_bfs_path(free, sr, sc, gr, gc):  # pragma: no cover - compiled
    """A shortest 4-connected path of free cells [k, 2] (row, col) from (sr, sc) to (gr, gc); empty if none."""
    h, w = free.shape
    if not (free[sr, sc] and free[gr, gc]):
        return np.zeros((0, 2), np.int64)
    pred = np.full(h * w, -1, np.int64)
    queue = np.empty(h * w, np.int64)
    src, dst = sr * w + sc, gr * w + gc
    pred[src] = src
    queue[0] = src
    head, tail = 0, 1
    while head < tail and pred[dst] < 0:
        cur = queue[head]
        head += 1
        r, c = cur // w, cur % w
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and free[rr, cc]:
                k = rr * w + cc
                if pred[k] < 0:
                    pred[k] = cur
                    queue[tail] = k
                    tail += 1
    if pred[dst] < 0:
        return np.zeros((0, 2), np.int64)
    n = 1
    k = dst
    while k != src:
        k = pred[k]
        n += 1
    out = np.empty((n, 2), np.int64)
    k = dst
    for i in range(n - 1, -1, -1):
        out[i, 0], out[i, 1] = k // w, k % w
        k = pred[k]
    return out


def _disc_window(world_map: Map, shape: tuple[int, int], px: float, py: float, rr: float, pad: int):
    """The working grid's window around a disc (``pad`` cells beyond it) as (rows, cols) slices, and
    which of its cell centres lie inside the disc; None when the window is empty."""
    g = world_map.grid_geometry()
    res, (x0, y0) = g["res"], g["origin"]
    h, w = shape
    r0, r1 = max(int((py - rr - y0) / res) - pad, 0), min(int((py + rr - y0) / res) + pad + 1, h)
    c0, c1 = max(int((px - rr - x0) / res) - pad, 0), min(int((px + rr - x0) / res) + pad + 1, w)
    if r0 >= r1 or c0 >= c1:
        return None
    yc = y0 + (np.arange(r0, r1) + 0.5) * res
    xc = x0 + (np.arange(c0, c1) + 0.5) * res
    return (slice(r0, r1), slice(c0, c1)), (xc[None, :] - px) ** 2 + (yc[:, None] - py) ** 2 < rr * rr


def _robot_free_cells(world_map: Map, robot_radius: float, standing: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """bool [H, W] on the map's working grid: the cell centre keeps ``robot_radius`` from the walls and
    is farther than ``reach`` from every standing centre."""
    free = world_map.clearance_mask(robot_radius).copy()
    for (px, py), rr in zip(standing, reach):
        hit = _disc_window(world_map, free.shape, px, py, rr, pad=1)
        if hit is not None:
            free[hit[0]] &= ~hit[1]
    return free


def _cut_nothing(world_map: Map, free: np.ndarray, centres: np.ndarray, reach: np.ndarray) -> bool:
    """Removes the discs from ``free`` one by one; True when no removal splits a connected part of the
    free cells in a window around its disc (so every path through a disc can go round it within the
    window, and the free space keeps its connections). False as soon as one may split something."""
    from scipy import ndimage

    for (px, py), rr in zip(centres, reach):
        hit = _disc_window(world_map, free.shape, px, py, rr, pad=2)
        if hit is None:
            continue
        where, inside = hit
        window = free[where]
        if not (window & inside).any():
            continue
        before, _ = ndimage.label(window)
        after_mask = window & ~inside
        after, count = ndimage.label(after_mask)
        if count and len(np.unique(before[after_mask])) != count:
            return False
        free[where] = after_mask
    return True
