"""Properties of the paper's generator over many random (config, seed) pairs in the training range."""

from __future__ import annotations

import numpy as np
import pytest

from marl_evo.maps import generate_map

N_PAIRS = 500


@pytest.fixture(scope="module")
def maps(check):
    return [(cfg, seed, generate_map(cfg, seed)) for cfg, seed in check.training_pairs(N_PAIRS)]


def test_the_pairs_cover_the_training_range(maps):
    rooms = {cfg.room_number for cfg, _, _ in maps}
    convexities = {cfg.convexity for cfg, _, _ in maps}
    assert rooms == {0, 1, 2, 3, 4}
    assert convexities == {1.0, 2.0, 3.0, 4.0, float("inf")}
    assert min(cfg.room_size for cfg, _, _ in maps) < 0.55 and max(cfg.room_size for cfg, _, _ in maps) > 0.95


def test_every_map_is_connected_for_the_robot(maps, check):
    """Independent of the generator: shapely grid, eroded by radius + margin, one component."""
    for cfg, seed, m in maps:
        labels, count, origin = check.reachable(m)
        assert count == 1, (cfg.variables(), seed, count)
        centres = [np.asarray(r.centroid.coords[0]) for r in m.rooms] or [
            np.asarray(m.free.centroid.coords[0])
        ]
        for c in centres:
            assert labels[check.cell_of(c, origin)] == 1, (cfg.variables(), seed, c)
        assert m.free.geom_type == "Polygon" and m.free.is_valid


def test_rooms_and_corridors_are_as_many_as_asked(maps):
    for cfg, _, m in maps:
        assert len(m.rooms) == cfg.room_number
        assert (
            len(m.corridors) == len(m.corridor_paths) == len(m.corridor_widths) == max(0, cfg.room_number - 1)
        )
        for room in m.rooms:
            assert m.free.buffer(1e-6).covers(room)


def test_sampled_positions_keep_their_clearance(maps, check):
    rng = np.random.default_rng(5)
    for k, (cfg, seed, m) in enumerate(maps[:150]):
        clearance = [0.0, 0.3, 0.6, 1.0][k % 4]
        pts = m.sample_free(rng, 64, clearance)
        assert pts.shape == (64, 2)
        assert check.wall_distance(m, pts).min() >= clearance - 1e-9
        assert check.point_segment_distance(pts, m.walls).min() >= clearance - 1e-9
        import shapely

        assert shapely.contains_xy(m.free, pts[:, 0], pts[:, 1]).all()


def test_walls_trace_the_whole_boundary(maps):
    for cfg, _, m in maps[:100]:
        w = m.walls
        assert np.isfinite(w).all()
        lengths = np.hypot(w[:, 2] - w[:, 0], w[:, 3] - w[:, 1])
        assert lengths.min() > 1e-9
        assert abs(lengths.sum() - m.free.boundary.length) < 1e-6 * m.free.boundary.length
        mids = (w[:, 0:2] + w[:, 2:4]) / 2.0
        import shapely

        assert shapely.distance(m.free.boundary, shapely.points(mids)).max() < 1e-9


def test_same_seed_same_map_and_different_seeds_differ(check):
    pairs = check.training_pairs(60, seed=11)
    for cfg, seed in pairs:
        a, b = generate_map(cfg, seed), generate_map(cfg, seed)
        assert np.array_equal(a.walls, b.walls)
        if cfg.room_number > 0:
            c = generate_map(cfg, seed + 1)
            assert a.walls.shape != c.walls.shape or not np.allclose(a.walls, c.walls)


def test_a_generator_gives_the_same_map_as_its_seed():
    from marl_evo.config import EnvConfig

    cfg = EnvConfig(room_number=4)
    assert np.array_equal(generate_map(cfg, 9).walls, generate_map(cfg, np.random.default_rng(9)).walls)


def test_wall_counts_stay_small(check):
    from marl_evo.config import EnvConfig

    counts = [
        len(generate_map(EnvConfig(room_number=4, convexity=c), s).walls)
        for s in range(10)
        for c in (1, 4, float("inf"))
    ]
    assert max(counts) <= 150
    nine = [len(generate_map(EnvConfig(room_number=9, convexity=1), s).walls) for s in range(5)]
    assert max(nine) <= 400
