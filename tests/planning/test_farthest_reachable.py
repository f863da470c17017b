"""`farthest_reachable`: the last candidate plan point in sight, as `reachable` decides it."""

from __future__ import annotations

import numpy as np

from marl_evo.planning.gap_planner import farthest_reachable, reachable
from marl_evo.world.geometry import lidar_scan


def test_farthest_reachable_is_the_last_true_of_reachable():
    """On random rooms of wall segments, for random points (NaN padding included) and candidate masks,
    the index is the last j of candidates & reachable (-1 where none), for several inflations."""
    rng = np.random.default_rng(0)
    m, k, beams, max_range = 40, 30, 72, 6.0
    walls = rng.uniform(-5.0, 5.0, (m, 4, 4))
    origin = rng.uniform(-1.0, 1.0, (m, 1, 2))
    ranges = lidar_scan(origin, rng.uniform(-np.pi, np.pi, (m, 1)), np.ones((m, 1), bool), walls,
                        np.full(m, 4), origin, np.zeros((m, 1)), np.zeros((m, 1), bool), beams, max_range)[:, 0]
    points = rng.uniform(-3.0, 3.0, (m, k, 2))
    points[rng.random((m, k)) < 0.1] = np.nan
    candidates = rng.random((m, k)) < 0.7
    candidates[:3] = False  # no candidate at all: -1
    radius = rng.uniform(0.2, 0.5, m)
    for inflation in (1.0, 1.05, 1.5):
        ok = candidates & reachable(ranges, points, radius, max_range, inflation)
        expected = np.where(ok.any(axis=1), k - 1 - np.argmax(ok[:, ::-1], axis=1), -1)
        got = farthest_reachable(ranges, points, candidates, radius, max_range, inflation)
        assert got.dtype == np.int64 and np.array_equal(got, expected)
        assert (got == -1).sum() >= 3 and (got >= 0).sum() > m // 2 and len(set(got.tolist())) > 5
