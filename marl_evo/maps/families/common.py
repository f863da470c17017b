"""What the map families share: the connection check's clearance, the error, obstacle scattering."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from shapely.geometry import Polygon

from marl_evo.config import EnvConfig
from marl_evo.maps.base import Map

CONNECTION_MARGIN = 0.1
"""Every map is connected for a disc of radius ``robot_radius + CONNECTION_MARGIN`` [m]."""


class MapGenerationError(RuntimeError):
    """A family could not build a valid, connected map for a config (and seed)."""


def connection_clearance(config: EnvConfig) -> float:
    """Clearance [m] with which every generated map must be connected."""
    return config.robot_radius + CONNECTION_MARGIN


def is_connected_map(m: Map, clearance: float) -> bool:
    """Where a disc of radius ``clearance`` fits is one piece, exactly (shapely) and on the grid."""
    eroded = m.eroded(clearance)
    return eroded.geom_type == "Polygon" and not eroded.is_empty and m.is_connected(clearance)


def passage_gap(config: EnvConfig) -> float:
    """Smallest gap [m] left between scattered obstacles and walls: the robot passes with margin."""
    return 2.0 * connection_clearance(config) + 0.3


def scatter(
    rng: np.random.Generator,
    side: float,
    count: int,
    make: Callable[[np.random.Generator], tuple[np.ndarray, float]],
    gap: float,
    placed: list[tuple[np.ndarray, float]] | None = None,
    attempts_per_obstacle: int = 60,
) -> list[tuple[Polygon, np.ndarray, float]]:
    """Up to ``count`` obstacles in the square [0, side]^2, by dart throwing.

    ``make(rng)`` returns (vertices [k, 2] around the origin, circumradius R). Obstacles keep
    ``gap`` from the square's sides and from each other's circumscribed discs, so the free space
    around them stays connected for any disc narrower than ``gap``. ``placed`` holds (centre, R) of
    obstacles already there. Returns (polygon, centre, R) for each obstacle placed.
    """
    discs = list(placed or [])
    out: list[tuple[Polygon, np.ndarray, float]] = []
    for _ in range(count):
        verts, radius = make(rng)
        lo, hi = gap + radius, side - gap - radius
        if lo >= hi:
            continue
        for _ in range(attempts_per_obstacle):
            centre = lo + (hi - lo) * rng.random(2)
            if all(np.hypot(*(centre - c)) >= radius + r + gap for c, r in discs):
                poly = Polygon(verts + centre)
                if poly.is_valid and poly.area > 0.0:
                    discs.append((centre, radius))
                    out.append((poly, centre, radius))
                break
    return out


def regular_polygon(rng: np.random.Generator, radius: float, sides: int, jitter: float = 0.0) -> np.ndarray:
    """Vertices [sides, 2] of a randomly turned regular polygon, radii jittered by +-jitter (fraction)."""
    turn = rng.random() * 2.0 * np.pi
    angles = turn + np.arange(sides) * 2.0 * np.pi / sides
    radii = radius * (1.0 - jitter * rng.random(sides))
    return np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
