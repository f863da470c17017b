"""Checks for maps that do not trust the generator: shapely point-in-polygon grids, scipy erosion."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from scipy import ndimage

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, paper_ranges

ROBOT_RADIUS = 0.5
MARGIN = 0.1


def free_grid(m, res: float = 0.1):
    """bool [H, W]: cell centres inside the free space (shapely), and the centres' coordinates."""
    x0, y0, x1, y1 = m.bounds
    xs = x0 + (np.arange(math.ceil((x1 - x0) / res)) + 0.5) * res
    ys = y0 + (np.arange(math.ceil((y1 - y0) / res)) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    return shapely.contains_xy(m.free, gx, gy), (x0, y0)


def disc(radius_cells: float) -> np.ndarray:
    r = math.ceil(radius_cells)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return xx * xx + yy * yy <= radius_cells * radius_cells


def reachable(m, radius: float = ROBOT_RADIUS + MARGIN, res: float = 0.1):
    """(labels, count, origin): 4-connected components of the free grid eroded by a disc of ``radius``."""
    free, origin = free_grid(m, res)
    eroded = ndimage.binary_erosion(free, structure=disc(radius / res), border_value=0)
    labels, count = ndimage.label(eroded)
    return labels, count, origin


def cell_of(point, origin, res: float = 0.1):
    return int((point[1] - origin[1]) // res), int((point[0] - origin[0]) // res)


def wall_distance(m, points: np.ndarray) -> np.ndarray:
    """Exact distance from points to the free space's boundary (shapely, not the map's walls)."""
    return shapely.distance(m.free.boundary, shapely.points(np.asarray(points)))


def point_segment_distance(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Exact min distance [n] from points to segments, written out here on purpose."""
    p = np.asarray(points, dtype=float)[:, None, :]
    a, b = walls[None, :, 0:2], walls[None, :, 2:4]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1).min(axis=1)


def training_pairs(count: int, seed: int = 2024):
    """(config, seed) pairs with every map variable drawn in the paper's training range."""
    ranges = paper_ranges()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        config = ranges.sample(rng, DESIGN_VARIABLES)
        out.append((config, int(rng.integers(1 << 31))))
    return out


@pytest.fixture(scope="session")
def check():
    return SimpleNamespace(
        free_grid=free_grid,
        reachable=reachable,
        cell_of=cell_of,
        wall_distance=wall_distance,
        point_segment_distance=point_segment_distance,
        training_pairs=training_pairs,
        robot_radius=ROBOT_RADIUS,
        margin=MARGIN,
        EnvConfig=EnvConfig,
    )
