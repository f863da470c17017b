"""The gap waypoint planner on synthetic scans: open space, doorways, corridors, dead ends, narrow gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_evo.planning.gap_planner import GAP_MERGED, find_gaps, gap_waypoints, reachable
from marl_evo.world.geometry import lidar_scan

R = 6.0
RADIUS = 0.5


def scan(walls, pos=(0.0, 0.0), heading: float = 0.0, beams: int = 360) -> np.ndarray:
    """A [1, B] scan from ``pos`` against wall segments [K, 4]."""
    walls = np.asarray(walls, dtype=np.float64).reshape(1, -1, 4)
    origin = np.asarray(pos, dtype=np.float64).reshape(1, 1, 2)
    if walls.shape[1] == 0:
        return np.full((1, beams), R)
    return lidar_scan(
        origin, np.array([[heading]]), np.ones((1, 1), bool), walls, np.array([walls.shape[1]]),
        origin, np.zeros((1, 1)), np.zeros((1, 1), bool), beams, R,
    )[0]


def wall_with_door(width: float, x: float = 2.0, extent: float = 20.0) -> list[list[float]]:
    h = width / 2
    return [[x, -extent, x, -h], [x, h, x, extent]]


def plan(walls, goal, **kw):
    return find_gaps(scan(walls, **kw), np.asarray([goal], dtype=np.float64), RADIUS, R)


def test_open_space_takes_the_goal():
    gaps = plan(np.zeros((0, 4)), (3.0, 1.0))
    assert gaps.found[0] and gaps.goal_visible[0]
    np.testing.assert_allclose(gaps.waypoints[0], [3.0, 1.0])


def test_open_space_goal_beyond_range_is_approached_in_its_direction():
    gaps = plan(np.zeros((0, 4)), (10.0, 0.0))
    wp = gaps.waypoints[0]
    assert gaps.found[0] and wp[0] > 4.0 and abs(wp[1]) < 1e-6


def test_goal_straight_through_a_doorway_is_in_sight():
    gaps = plan(wall_with_door(1.6), (8.0, 0.0))
    assert gaps.goal_visible[0]
    np.testing.assert_allclose(gaps.waypoints[0], [8.0, 0.0])


def test_doorway_waypoint_goes_through_the_door():
    gaps = plan(wall_with_door(1.6), (8.0, 2.0))
    wp = gaps.waypoints[0]
    assert gaps.found[0] and not gaps.goal_visible[0]
    assert wp[0] > 2.0 and abs(wp[1]) < 0.8 - RADIUS + 1e-9
    # the door's gap: its inflated sides are directions in which the robot's disc runs through the door
    half_angle = math.atan2(0.8, 2.0)
    angles_a = np.arctan2(gaps.side_a[0, :, 1], gaps.side_a[0, :, 0])
    angles_b = np.arctan2(gaps.side_b[0, :, 1], gaps.side_b[0, :, 0])
    door = np.flatnonzero(gaps.valid()[0] & (np.abs(angles_a) < half_angle) & (np.abs(angles_b) < half_angle))
    assert len(door) == 1
    ends = 2.6 * np.stack([np.cos([angles_a[door[0]], angles_b[door[0]]]), np.sin([angles_a[door[0]], angles_b[door[0]]])], 1)
    assert reachable(scan(wall_with_door(1.6)), ends[None], RADIUS, R).all()


def door_crossing(wp: np.ndarray, x: float = 2.0) -> float:
    """Where the straight run from the origin to ``wp`` crosses the line of the wall at ``x``."""
    assert wp[0] > x
    return float(wp[1] * x / wp[0])


def test_doorway_waypoint_is_biased_to_the_goal_side():
    left = door_crossing(plan(wall_with_door(2.4), (8.0, 4.0)).waypoints[0])
    right = door_crossing(plan(wall_with_door(2.4), (8.0, -4.0)).waypoints[0])
    assert 0.1 < left <= 1.2 - RADIUS and -(1.2 - RADIUS) <= right < -0.1


def test_door_seen_at_an_angle_is_merged_into_one_swept_gap():
    # jambs at 2 m and a wall 3 m behind: the range jumps up at one jamb and down at the other
    walls = [[2, -20, 2, -0.2], [2, 1.6, 2, 20], [5, -20, 5, 20]]
    gaps = plan(walls, (4.5, 3.0))
    assert not gaps.goal_visible[0]
    kinds = gaps.kind[0, : gaps.count[0]]
    assert GAP_MERGED in kinds
    wp = gaps.waypoints[0]
    assert wp[0] < 5.0 - RADIUS
    assert -0.2 + RADIUS <= door_crossing(wp) <= 1.6 - RADIUS


def test_corridor_waypoint_runs_along_it():
    walls = [[-5, -1, 30, -1], [-5, 1, 30, 1]]
    gaps = plan(walls, (10.0, 0.0))
    wp = gaps.waypoints[0]
    assert gaps.found[0] and wp[0] > 4.0 and abs(wp[1]) <= 1.0 - RADIUS


def test_blocked_corridor_offers_no_way_ahead():
    walls = [[-5, -1, 3, -1], [-5, 1, 3, 1], [3, -1, 3, 1]]
    gaps = plan(walls, (10.0, 0.0))
    valid = gaps.valid()[0]
    ahead = valid & (gaps.waypoint[0, :, 0] > 0.0)
    assert not ahead.any()
    assert gaps.waypoints[0, 0] < 0.0  # the only way out is back


def test_gap_too_narrow_for_the_robot_is_not_taken():
    narrow = plan(wall_with_door(0.8), (8.0, 0.0))
    assert not narrow.goal_visible[0]
    through = narrow.valid()[0] & (narrow.waypoint[0, :, 0] > 2.0) & (np.abs(narrow.waypoint[0, :, 1]) < 0.4)
    assert not through.any()
    assert not (narrow.waypoints[0, 0] > 2.0 and abs(narrow.waypoints[0, 1]) < 0.4)
    wide = plan(wall_with_door(1.2), (8.0, 0.0))  # just wider than the robot: taken
    assert abs(door_crossing(wide.waypoints[0])) < 0.6 - RADIUS + 1e-9


def test_goal_in_sight_inside_a_closed_room_is_taken():
    room = [[-3, -3, 3, -3], [3, -3, 3, 3], [3, 3, -3, 3], [-3, 3, -3, -3]]
    gaps = plan(room, (1.5, -1.0))
    assert gaps.goal_visible[0]
    np.testing.assert_allclose(gaps.waypoints[0], [1.5, -1.0])


def test_goal_behind_a_wall_is_not_in_sight():
    gaps = plan([[1.0, -3, 1.0, 3]], (2.0, 0.0))
    assert not gaps.goal_visible[0]


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_rotating_the_scan_rotates_the_waypoint(heading):
    walls = np.asarray(wall_with_door(1.6), dtype=np.float64)
    goal = np.array([8.0, 0.0])
    base = find_gaps(scan(walls), goal[None], RADIUS, R).waypoints[0]
    c, s = math.cos(heading), math.sin(heading)
    local_goal = np.array([c * goal[0] + s * goal[1], -s * goal[0] + c * goal[1]])
    turned = find_gaps(scan(walls, heading=heading), local_goal[None], RADIUS, R).waypoints[0]
    world = np.array([c * turned[0] - s * turned[1], s * turned[0] + c * turned[1]])
    np.testing.assert_allclose(world, base, atol=0.05)


def test_batched_scans_match_one_at_a_time():
    cases = [
        (wall_with_door(1.6), (8.0, 0.0)),
        ([[-5, -1, 30, -1], [-5, 1, 30, 1]], (10.0, 0.0)),
        (np.zeros((0, 4)), (2.0, 2.0)),
        ([[2, -20, 2, -0.2], [2, 1.6, 2, 20], [5, -20, 5, 20]], (4.5, 0.7)),
    ]
    ranges = np.concatenate([scan(w) for w, _ in cases])
    goals = np.array([g for _, g in cases], dtype=np.float64)
    wp, found = gap_waypoints(ranges, goals, RADIUS, R)
    for i, (w, g) in enumerate(cases):
        one, ok = gap_waypoints(scan(w), np.array([g], dtype=np.float64), RADIUS, R)
        np.testing.assert_array_equal(wp[i], one[0])
        assert found[i] == ok[0]


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="ranges"):
        find_gaps(np.ones(10), np.zeros((1, 2)), RADIUS, R)
    with pytest.raises(ValueError, match="max_range"):
        find_gaps(np.ones((1, 36)), np.zeros((1, 2)), RADIUS, 0.0)


def test_agent_pressed_against_a_corner_slides_off_it_towards_the_goal():
    # the goal lies past a wall corner that touches the agent: no gap takes it there, so the waypoint is
    # a short straight run the agent can make, off the corner and nearer the goal (not through the wall)
    walls = [[0.5, 0.0, 0.5, 5.0], [0.5, 0.0, 5.0, 0.0]]
    gaps = plan(walls, (3.0, 3.0), pos=(0.0, -0.5))
    wp = gaps.waypoints[0]
    assert not gaps.found[0] and not gaps.goal_visible[0]
    assert np.hypot(*wp) <= 1.0 + 1e-9
    assert reachable(scan(walls, pos=(0.0, -0.5)), wp[None, None], RADIUS, R).all()
    assert np.hypot(*(wp - (3.0, 3.0))) < np.hypot(3.0, 3.0)
