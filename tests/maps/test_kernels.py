"""The compiled segment-clearance kernel agrees with the numpy distance matrix it replaces."""

import numpy as np
import pytest

from marl_evo.maps.kernels import (
    nearest_segment_distance,
    point_segment_distance,
    segment_segment_distance,
    segments_clear,
)


def _reference(a, b, walls, clearance):
    dist = segment_segment_distance(a, b, walls).min(axis=1)
    return (dist >= clearance) & (dist > 0.0)


@pytest.mark.parametrize("seed", range(20))
def test_segments_clear_matches_the_distance_matrix(seed):
    rng = np.random.default_rng(seed)
    walls = rng.uniform(0.0, 10.0, (40, 4))
    a = rng.uniform(0.0, 10.0, (300, 2))
    b = a + rng.normal(0.0, 2.0, (300, 2))
    for clearance in (0.0, 0.05, 0.3, 1.0):
        np.testing.assert_array_equal(segments_clear(a, b, walls, clearance), _reference(a, b, walls, clearance))


def test_segments_clear_on_grid_aligned_walls_at_the_clearance():
    # axis-aligned walls exactly `clearance` away, touching ends, zero-length segments and walls
    walls = np.array([[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 4.0], [2.0, 2.0, 2.0, 2.0]])
    a = np.array([[1.0, 0.5], [1.0, 0.5], [0.0, 0.0], [3.0, 3.0], [1.0, 1.0], [2.0, 1.5]])
    b = np.array([[3.0, 0.5], [3.5, 0.5], [1.0, 1.0], [3.0, 3.0], [3.0, 3.0], [2.0, 1.5]])
    for clearance in (0.0, 0.5, 0.5 + 1e-12, 0.25):
        np.testing.assert_array_equal(segments_clear(a, b, walls, clearance), _reference(a, b, walls, clearance))


def test_segments_clear_names_mismatched_lengths():
    with pytest.raises(ValueError, match="a has 2 points, b has 1"):
        segments_clear(np.zeros((2, 2)), np.zeros((1, 2)), np.zeros((1, 4)), 0.1)


def test_nearest_segment_distance_is_the_matrix_minimum():
    rng = np.random.default_rng(3)
    walls = rng.uniform(0.0, 10.0, (30, 4))
    points = rng.uniform(0.0, 10.0, (200, 2))
    np.testing.assert_array_equal(nearest_segment_distance(points, walls), point_segment_distance(points, walls).min(axis=1))
