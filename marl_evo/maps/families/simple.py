"""Open-area map families for the experiments: "empty", "open", "forest", "campus" and "irregular".

Each is a square of side ``arena_size`` with obstacles scattered inside it (none for "empty").
Obstacles keep `passage_gap` (1.5 m for the default robot) from the sides and from each other's
circumscribed discs, so the free space stays connected for the robot with margin; each map is
checked on its clearance grid as well, and retried with the same generator if the check fails.

- empty: nothing inside (the dynamic experiment's open room).
- open: no walls at all; the square only bounds where starts, goals and paths are drawn.
- forest: small posts, regular 4- to 6-gons 0.3-0.6 m across, about one per 12 m^2.
- campus: rectangular buildings 1.5-4 m a side (most axis-aligned, some turned) and posts.
- irregular: irregular obstacles 2-5 m across: star-shaped polygons with random radii and random
  convex hulls.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import MultiPoint, box

from marl_evo.config import EnvConfig
from marl_evo.maps.base import Map
from marl_evo.maps.families.common import (
    MapGenerationError,
    connection_clearance,
    is_connected_map,
    passage_gap,
    regular_polygon,
    scatter,
)
from marl_evo.maps.registry import register_map_family

MAX_TRIES = 20


def _post(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    radius = 0.15 + 0.15 * rng.random()
    sides = int(rng.integers(4, 7))
    return regular_polygon(rng, radius, sides, jitter=0.15), radius


def _building(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    w, h = 1.5 + 2.5 * rng.random(2)
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
    if rng.random() < 0.3:
        t = rng.random() * np.pi / 2.0
        c, s = np.cos(t), np.sin(t)
        corners = corners @ np.array([[c, s], [-s, c]])
    return corners, float(np.hypot(w, h) / 2.0)


def _irregular(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    radius = 1.0 + 1.5 * rng.random()
    if rng.random() < 0.6:  # star-shaped: jittered angles, random radii
        k = int(rng.integers(6, 12))
        step = 2.0 * np.pi / k
        angles = rng.random() * 2.0 * np.pi + step * (np.arange(k) + 0.7 * (rng.random(k) - 0.5))
        radii = radius * (0.5 + 0.5 * rng.random(k))
        verts = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    else:  # a random convex hull
        k = int(rng.integers(5, 10))
        angles = rng.random(k) * 2.0 * np.pi
        radii = radius * np.sqrt(0.3 + 0.7 * rng.random(k))
        pts = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        hull = MultiPoint(pts).convex_hull
        if hull.geom_type != "Polygon":
            return regular_polygon(rng, radius, 5, jitter=0.3), radius
        verts = np.asarray(hull.exterior.coords)[:-1]
    return verts, float(np.hypot(verts[:, 0], verts[:, 1]).max())


def _square_with(config: EnvConfig, rng: np.random.Generator, family: str, plan) -> Map:
    side = config.arena_size
    gap = passage_gap(config)
    for _ in range(MAX_TRIES):
        placed = plan(rng, side, gap)
        arena = box(0.0, 0.0, side, side)
        if placed:
            free = arena.difference(shapely.union_all([p for p, _, _ in placed]))
        else:
            free = arena
        if free.geom_type != "Polygon" or not free.is_valid:
            continue
        m = Map(free, family)
        if is_connected_map(m, connection_clearance(config)):
            return m
    raise MapGenerationError(
        f"{family}: no connected map in {MAX_TRIES} tries for arena_size={config.arena_size}, "
        f"robot_radius={config.robot_radius}"
    )


@register_map_family("empty")
def build_empty(config: EnvConfig, rng: np.random.Generator) -> Map:
    """One open square of side ``arena_size``."""
    a = config.arena_size
    return Map(box(0.0, 0.0, a, a), "empty")


@register_map_family("open")
def build_open(config: EnvConfig, rng: np.random.Generator) -> Map:
    """An open plane without walls; starts, goals and paths are drawn in a square of side
    ``arena_size`` (the setting of GA3C-CADRL's home simulator, gym-collision-avoidance)."""
    a = config.arena_size
    return Map(box(0.0, 0.0, a, a), "open", walled=False)


@register_map_family("forest")
def build_forest(config: EnvConfig, rng: np.random.Generator) -> Map:
    """A square with random small posts."""

    def plan(rng, side, gap):
        return scatter(rng, side, round(side * side / 12.0), _post, gap)

    return _square_with(config, rng, "forest", plan)


@register_map_family("campus")
def build_campus(config: EnvConfig, rng: np.random.Generator) -> Map:
    """A square with random rectangular buildings and posts."""

    def plan(rng, side, gap):
        buildings = scatter(rng, side, round(side * side / 60.0), _building, gap)
        discs = [(c, r) for _, c, r in buildings]
        posts = scatter(rng, side, round(side * side / 40.0), _post, gap, placed=discs)
        return buildings + posts

    return _square_with(config, rng, "campus", plan)


@register_map_family("irregular")
def build_irregular(config: EnvConfig, rng: np.random.Generator) -> Map:
    """A square with irregular polygonal obstacles."""

    def plan(rng, side, gap):
        return scatter(rng, side, round(side * side / 45.0), _irregular, gap)

    return _square_with(config, rng, "irregular", plan)
