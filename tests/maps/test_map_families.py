"""Every registered map family: connected, deterministic, sampling works, walls finite."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_evo.config import EnvConfig
from marl_evo.maps import generate_map, map_family_names

WALLED = sorted(set(map_family_names()) - {"open"})


@pytest.mark.parametrize("family", WALLED)
def test_family_common_checks(family, check):
    for seed in range(4):
        cfg = EnvConfig(map_family=family, room_number=4)
        m = generate_map(cfg, seed)
        assert m.family == family
        assert np.isfinite(m.walls).all() and len(m.walls) >= 4
        _, count, _ = check.reachable(m)
        assert count == 1, (family, seed)
        assert m.is_connected(check.robot_radius + check.margin)
        assert np.array_equal(generate_map(cfg, seed).walls, m.walls)
        pts = m.sample_free(np.random.default_rng(seed), 50, 0.6)
        assert (check.wall_distance(m, pts) >= 0.6 - 1e-9).all()
        start, goal, length = m.longest_shortest_path(0.6)
        assert math.isfinite(length) and length > 5.0
        path = m.shortest_path(start, goal, 0.6)
        assert path is not None and m.segment_is_free(path[:-1], path[1:], 0.6 * 0.999).all()


def test_open_plane_has_no_walls():
    cfg = EnvConfig(map_family="open", arena_size=12.0)
    m = generate_map(cfg, 0)
    assert m.family == "open" and not m.walled
    assert m.walls.shape == (0, 4) and m.obstacles == ()
    pts = m.sample_free(np.random.default_rng(0), 200, 0.6)
    assert ((pts >= 0.0) & (pts <= 12.0)).all()  # drawn in the square
    assert np.isinf(m.distance_to_walls(np.array([[100.0, 100.0]]))).all()
    assert m.is_connected(0.6)


@pytest.mark.parametrize("family", ["forest", "campus", "irregular"])
def test_scattered_families_have_obstacles_and_differ_by_seed(family):
    a, b = generate_map(EnvConfig(map_family=family), 0), generate_map(EnvConfig(map_family=family), 1)
    assert len(a.free.interiors) >= 5
    assert a.walls.shape != b.walls.shape or not np.allclose(a.walls, b.walls)
    assert a.rooms == () and a.corridors == () and a.corridor_paths == ()


def test_forest_posts_are_small_and_irregular_obstacles_are_not_boxes():
    from shapely.geometry import Polygon

    forest = generate_map(EnvConfig(map_family="forest"), 2)
    sizes = [max(np.ptp(np.asarray(r.coords), axis=0)) for r in forest.free.interiors]
    assert 0.2 <= min(sizes) and max(sizes) <= 0.65
    irregular = generate_map(EnvConfig(map_family="irregular"), 2)
    holes = [Polygon(r) for r in irregular.free.interiors]
    assert any(len(h.exterior.coords) - 1 > 4 for h in holes)
    assert any(h.area < h.convex_hull.area * 0.97 for h in holes)  # some are not convex


def test_empty_is_one_open_square():
    m = generate_map(EnvConfig(map_family="empty", arena_size=12.0), 0)
    assert len(m.walls) == 4 and math.isclose(m.area, 144.0)
