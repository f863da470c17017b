"""The global planner on known maps: paths found, no path, near-exact shortest lengths, plan goals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import box

from marl_evo import EnvConfig
from marl_evo.maps import Map, generate_map
from marl_evo.planning.global_planner import (
    GlobalPlanner,
    map_from_walls,
    plan_path,
    polyline_length,
    resample,
)
from marl_evo.world.state import WorldState

CLEARANCE = 0.6


def l_shaped() -> Map:
    """A corridor 2 m wide running east, then north: inner corner at (8, 2)."""
    return Map(box(0, 0, 10, 2).union(box(8, 0, 10, 10)), "test")


def exact_around_corner(a, b, corner, c: float) -> float:
    """Shortest length from a to b wrapping round a disc of radius c at a convex ``corner`` of the
    obstacle (tangent, arc, tangent); the path goes the way round that faces away from the obstacle,
    through the reflex angle between the corner-to-a and corner-to-b directions."""
    oa, ob = np.subtract(a, corner), np.subtract(b, corner)
    da, db = np.hypot(*oa), np.hypot(*ob)
    reflex = 2 * math.pi - math.acos(float(oa @ ob) / (da * db))
    return math.sqrt(da**2 - c**2) + math.sqrt(db**2 - c**2) + c * (reflex - math.acos(c / da) - math.acos(c / db))


def state_on(world: Map, start, goal, radius: float = 0.5) -> WorldState:
    walls = world.walls
    state = WorldState.zeros(1, 1, len(walls))
    state.walls[0, : len(walls)] = walls
    state.n_walls[0] = len(walls)
    state.pos[0, 0], state.goal[0, 0], state.radius[0, 0], state.key[0] = start, goal, radius, 11
    return state


def test_map_from_walls_rebuilds_the_free_space():
    world = generate_map(EnvConfig(room_number=4), 3)
    rebuilt = map_from_walls(world.walls)
    assert rebuilt is not None
    assert rebuilt.free.symmetric_difference(world.free).area < 1e-9
    assert map_from_walls(world.walls) is rebuilt  # cached
    assert map_from_walls(np.zeros((0, 4))) is None


def test_path_found_around_the_corner_keeps_clearance():
    world = l_shaped()
    path = plan_path(world, (1.0, 1.0), (9.0, 9.0), CLEARANCE)
    assert path is not None
    np.testing.assert_allclose(path[0], [1, 1])
    np.testing.assert_allclose(path[-1], [9, 9])
    assert world.segment_is_free(path[:-1], path[1:], CLEARANCE * 0.999).all()


def test_shortest_length_within_a_grid_cell_of_the_exact_one():
    world = l_shaped()
    a, b = (1.0, 1.0), (9.0, 9.0)
    length = polyline_length(plan_path(world, a, b, CLEARANCE))
    exact = exact_around_corner(a, b, (8.0, 2.0), CLEARANCE)
    assert exact - 1e-6 <= length <= exact + world.grid_resolution


def test_no_path_between_disconnected_rooms():
    world = Map(box(0, 0, 4, 4).union(box(6, 0, 10, 4)), "test")
    assert plan_path(world, (2, 2), (8, 2), CLEARANCE) is None
    # too narrow a corridor for the clearance: no path either
    narrow = Map(box(0, 0, 4, 4).union(box(4, 1.6, 6, 2.4)).union(box(6, 0, 10, 4)), "test")
    assert plan_path(narrow, (2, 2), (8, 2), CLEARANCE) is None
    assert plan_path(narrow, (2, 2), (8, 2), 0.3) is not None


def test_start_pressed_against_a_wall_still_gets_a_path():
    world = l_shaped()
    path = plan_path(world, (1.0, 0.3), (9.0, 9.0), CLEARANCE)
    assert path is not None
    np.testing.assert_allclose(path[0], [1.0, 0.3])
    assert world.segment_is_free(path[1:-1], path[2:], CLEARANCE * 0.999).all()


def test_open_plane_plans_straight():
    np.testing.assert_allclose(plan_path(None, (0, 0), (3, 4), CLEARANCE), [[0, 0], [3, 4]])


def test_resample_spacing_and_ends():
    pts = resample(np.array([[0, 0], [1, 0], [1, 1]]), 0.25)
    np.testing.assert_allclose(pts[0], [0, 0])
    np.testing.assert_allclose(pts[-1], [1, 1])
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 0.25 + 1e-12


def test_plan_goal_is_the_farthest_plan_point_within_the_lookahead():
    world = l_shaped()
    state = state_on(world, (1.0, 1.0), (9.0, 9.0))
    planner = GlobalPlanner(lookahead=3.0)
    goal = planner.update(state, np.ones((1, 1), bool))[0]
    assert np.hypot(*(goal - state.pos[0, 0])) == pytest.approx(3.0, abs=0.1)
    # near the end the plan goal is the goal itself
    state.pos[0, 0] = (9.0, 7.5)
    planner = GlobalPlanner(lookahead=3.0)
    np.testing.assert_allclose(planner.update(state, np.ones((1, 1), bool))[0], [9.0, 9.0])


def test_progress_follows_the_agent_and_straying_replans():
    world = l_shaped()
    state = state_on(world, (1.0, 1.0), (9.0, 9.0))
    planner = GlobalPlanner(lookahead=3.0, corridor=1.0)
    mask = np.ones((1, 1), bool)
    planner.update(state, mask)
    plan = planner.plan_of(0, 0)
    state.pos[0, 0] = plan[30] + (0.0, 0.2)
    planner.update(state, mask)
    assert planner.plans[(0, 0)].progress == 30 and planner.replans == 0
    state.pos[0, 0] = plan[45] + (0.0, -0.5)  # beside the plan, within the corridor: kept
    planner.update(state, mask)
    assert planner.replans == 0 and planner.plans[(0, 0)].progress == 45
    state.pos[0, 0] = (9.0, 6.0)  # far from the plan around its progress point: replanned from here
    planner.update(state, mask)
    assert planner.replans == 1
    np.testing.assert_allclose(planner.plan_of(0, 0)[0], [9.0, 6.0])


def test_new_episode_or_goal_replans_and_no_path_falls_back_to_the_goal():
    world = Map(box(0, 0, 4, 4).union(box(6, 0, 10, 4)), "test")
    state = state_on(world, (2, 2), (8, 2))
    planner = GlobalPlanner()
    goal = planner.update(state, np.ones((1, 1), bool))[0]
    np.testing.assert_allclose(goal, [8, 2])
    assert not planner.plans[(0, 0)].found
    state.goal[0, 0] = (3, 3)
    np.testing.assert_allclose(planner.update(state, np.ones((1, 1), bool))[0], [3, 3])
    assert planner.plans[(0, 0)].found
    planner.reset(np.array([0]))
    assert planner.plans == {}


def test_margin_falls_back_where_the_map_is_too_narrow_for_it():
    # a corridor 1.4 m wide (the narrowest the generator builds): 0.7 m clearance at its centre
    world = Map(box(0, 0, 4, 4).union(box(4, 1.3, 6, 2.7)).union(box(6, 0, 10, 4)), "test")
    state = state_on(world, (2, 2), (8, 2))
    planner = GlobalPlanner(margin=0.4)
    planner.update(state, np.ones((1, 1), bool))
    assert planner.plans[(0, 0)].found
    assert plan_path(world, (2, 2), (8, 2), 0.9) is None
