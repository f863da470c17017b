"""The Map type on hand-made geometry: walls, grids, exact queries, sampling, paths, errors."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from marl_evo.config import MAP_FAMILIES, EnvConfig
from marl_evo.maps import Map, generate_map, map_family_names
from marl_evo.maps.registry import get_map_family, register_map_family


def u_shape() -> Map:
    """Two 2 m wide legs joined at the bottom: a U of outer size 6 x 6."""
    free = shapely.union_all([box(0, 0, 2, 6), box(0, 0, 6, 2), box(4, 0, 6, 6)])
    return Map(free, "test")


def test_walls_merge_collinear_edges():
    assert len(Map(box(0, 0, 4, 3), "t").walls) == 4
    two = shapely.union_all([box(0, 0, 2, 1), box(2, 0, 4, 1)])  # shares an edge: one rectangle
    assert len(Map(two, "t").walls) == 4
    assert len(u_shape().walls) == 8
    holed = Polygon([(0, 0), (10, 0), (10, 10), (0, 10)], [[(4, 4), (6, 4), (6, 6), (4, 6)]])
    m = Map(holed, "t")
    assert len(m.walls) == 8
    assert m.walls.dtype == np.float64 and m.walls.shape == (8, 4)
    assert len(m.obstacles) == 2  # the frame around the map and the hole
    assert math.isclose(sum(o.area for o in m.obstacles), 12 * 12 - 100 + 4)


def test_bounds_add_the_margin():
    m = Map(box(0, 0, 4, 3), "t", margin=0.5)
    assert m.bounds == (-0.5, -0.5, 4.5, 3.5)


@pytest.mark.parametrize("res", [0.1, 0.25, 0.37])
def test_occupancy_matches_point_in_polygon(res):
    for m in [
        u_shape(),
        generate_map(EnvConfig(room_number=4, convexity=1), 3),
        generate_map(EnvConfig(map_family="forest"), 1),
    ]:
        grid, (x0, y0) = m.occupancy(res)
        h, w = grid.shape
        assert (x0, y0) == m.bounds[:2]
        assert x0 + w * res >= m.bounds[2] - 1e-9 and y0 + h * res >= m.bounds[3] - 1e-9
        xs = x0 + (np.arange(w) + 0.5) * res
        ys = y0 + (np.arange(h) + 0.5) * res
        gx, gy = np.meshgrid(xs, ys)
        inside = shapely.contains_xy(m.free, gx, gy)
        on_edge = shapely.distance(m.free.boundary, shapely.points(gx, gy)) < 1e-9
        assert np.array_equal(grid[~on_edge], ~inside[~on_edge])


def test_occupancy_cell_convention():
    m = Map(box(0, 0, 1, 1), "t", margin=1.0)
    grid, (x0, y0) = m.occupancy(0.5)
    assert (x0, y0) == (-1.0, -1.0) and grid.shape == (6, 6)
    # cells (2..3, 2..3) cover [0, 1]^2
    expected = np.ones((6, 6), dtype=bool)
    expected[2:4, 2:4] = False
    assert np.array_equal(grid, expected)


def test_distance_and_is_free_are_exact():
    rng = np.random.default_rng(0)
    m = generate_map(EnvConfig(room_number=3, convexity=2), 4)
    x0, y0, x1, y1 = m.bounds
    pts = rng.uniform([x0, y0], [x1, y1], size=(2000, 2))
    ref = shapely.distance(m.free.boundary, shapely.points(pts))
    assert np.allclose(m.distance_to_walls(pts), ref, atol=1e-9)
    inside = shapely.contains_xy(m.free, pts[:, 0], pts[:, 1])
    for c in (0.0, 0.5, 1.2):
        assert np.array_equal(m.is_free(pts, c), inside & (ref >= c))


def test_segment_is_free():
    m = u_shape()
    assert m.segment_is_free([1, 1], [1, 5])
    assert m.segment_is_free([1, 1], [5, 1])
    assert not m.segment_is_free([1, 5], [5, 5])  # across the gap between the legs
    assert m.segment_is_free([1, 1], [1, 5], 0.9)
    assert not m.segment_is_free([1, 1], [1, 5], 1.1)
    assert not m.segment_is_free([1.0, 1.0], [7.0, 1.0])  # leaves the map
    # vectorised, against a shapely reference away from the threshold
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 6, size=(400, 2))
    b = rng.uniform(0, 6, size=(400, 2))
    got = m.segment_is_free(a, b, 0.3)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    dist = shapely.distance(m.free.boundary, lines)
    within = shapely.within(lines, m.free)
    ref = within & (dist >= 0.3)
    clear = np.abs(dist - 0.3) > 1e-6
    assert np.array_equal(got[clear], ref[clear])


def test_shortest_path_around_the_u():
    m = u_shape()
    a, b = np.array([1.0, 5.0]), np.array([5.0, 5.0])
    path = m.shortest_path(a, b, 0.5)
    assert path is not None
    assert np.allclose(path[0], a) and np.allclose(path[-1], b)
    length = m.shortest_path_length(a, b, 0.5)
    assert math.isclose(length, np.hypot(*np.diff(path, axis=0).T).sum())
    # down the left leg to y = 1.5, across, up the right leg: about 3.5 + 3 + 3.5 = 10
    assert 9.5 < length < 10.6
    assert m.segment_is_free(path[:-1], path[1:], 0.5 * 0.999).all()
    assert m.shortest_path(a, b, 1.1) is None  # the legs are 2 m wide
    assert m.shortest_path_length(a, b, 1.1) == math.inf
    assert m.shortest_path(a, np.array([3.0, 5.0]), 0.5) is None  # the goal is in a wall


def test_unreachable_and_connectivity():
    two = Map(MultiPolygon([box(0, 0, 3, 3), box(5, 0, 8, 3)]), "t")
    assert not two.is_connected(0.5)
    assert two.shortest_path([1.5, 1.5], [6.5, 1.5], 0.5) is None
    neck = Map(shapely.union_all([box(0, 0, 4, 4), box(4, 1.5, 7, 2.5), box(7, 0, 11, 4)]), "t")
    assert neck.is_connected(0.4)
    assert not neck.is_connected(0.6)
    assert math.isfinite(neck.shortest_path_length([2, 2], [9, 2], 0.4))
    assert neck.shortest_path_length([2, 2], [9, 2], 0.6) == math.inf


def test_longest_shortest_path_in_a_long_corridor():
    m = Map(box(0, 0, 20, 2), "t")
    start, goal, length = m.longest_shortest_path(0.5)
    assert m.is_free(np.stack([start, goal]), 0.5).all()
    assert 18.6 < length <= 19.0 + 1e-9
    assert min(start[0], goal[0]) < 0.7 and max(start[0], goal[0]) > 19.3


def test_sample_free_is_uniform_and_deterministic():
    m = Map(box(0, 0, 10, 10), "t")
    pts = m.sample_free(np.random.default_rng(3), 20000, 1.0)
    assert pts.min() >= 1.0 and pts.max() <= 9.0
    frac_left = np.mean(pts[:, 0] < 5.0)
    frac_corner = np.mean((pts[:, 0] < 3.0) & (pts[:, 1] < 3.0))
    assert abs(frac_left - 0.5) < 0.02
    assert abs(frac_corner - 4.0 / 64.0) < 0.01
    again = m.sample_free(np.random.default_rng(3), 20000, 1.0)
    assert np.array_equal(pts, again)
    assert m.sample_free(np.random.default_rng(3), 0, 1.0).shape == (0, 2)


def test_sample_free_in_thin_space_and_errors():
    m = u_shape()
    pts = m.sample_free(np.random.default_rng(0), 500, 0.9)  # only a 0.2 m band in each leg
    assert (m.distance_to_walls(pts) >= 0.9).all()
    with pytest.raises(ValueError, match="clearance"):
        m.sample_free(np.random.default_rng(0), 5, 1.5)
    with pytest.raises(ValueError):
        m.sample_free(np.random.default_rng(0), -1, 0.1)


def test_map_is_immutable_and_pickles():
    m = generate_map(EnvConfig(room_number=2), 0)
    with pytest.raises(AttributeError):
        m.family = "other"
    with pytest.raises(ValueError):
        m.walls[0, 0] = 1.0
    clone = pickle.loads(pickle.dumps(m))
    assert np.array_equal(clone.walls, m.walls)
    assert clone.family == "rooms" and len(clone.rooms) == 2
    assert all(np.array_equal(a, b) for a, b in zip(clone.corridor_paths, m.corridor_paths))


def test_bad_input():
    with pytest.raises(ValueError, match="Polygon"):
        Map(LineString([(0, 0), (1, 1)]), "t")
    with pytest.raises(ValueError, match="valid"):
        Map(Polygon([(0, 0), (2, 2), (2, 0), (0, 2)]), "t")  # a bow tie
    with pytest.raises(ValueError, match="empty"):
        Map(Polygon(), "t")
    with pytest.raises(ValueError, match="map_family"):
        EnvConfig(map_family="no-such-family")
    with pytest.raises(ValueError, match="unknown map family"):
        get_map_family("no-such-family")
    with pytest.raises(ValueError, match="seed"):
        generate_map(EnvConfig(), "seven")
    with pytest.raises(ValueError):
        u_shape().occupancy(0.0)


def test_registered_families():
    assert {"rooms", "empty", "forest", "campus", "irregular"} <= set(map_family_names())


def test_registered_families_are_the_configs():
    # the config validates map_family against its own tuple; the registry holds the builders
    assert sorted(map_family_names()) == sorted(MAP_FAMILIES)
    assert len(set(MAP_FAMILIES)) == len(MAP_FAMILIES)
    for name in MAP_FAMILIES:
        assert EnvConfig(map_family=name).map_family == name
    with pytest.raises(ValueError, match="MAP_FAMILIES"):
        register_map_family("no-such-family")
