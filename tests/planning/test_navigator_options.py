"""Navigator settings by the wrapped controller, and plans remembered across identical episodes."""

from __future__ import annotations

import numpy as np
from shapely.geometry import box

from marl_evo.controllers.base import Controller
from marl_evo.maps import Map
from marl_evo.planning import global_planner
from marl_evo.planning.global_planner import cached_plan_path
from marl_evo.planning.navigator import (
    SIGHT_INFLATION,
    WALL_BLIND_MARGIN,
    WALL_BLIND_SIGHT,
    WaypointNavigator,
)


class Still(Controller):
    def __init__(self, observation):
        self.observation = observation

    def act(self, state, mask, obs):
        return np.zeros(state.pos.shape)


def test_a_controller_blind_to_walls_gets_plans_farther_from_them():
    blind = WaypointNavigator(Still("ga3c"))
    assert blind.planner.margin == WALL_BLIND_MARGIN and blind.sight_inflation == WALL_BLIND_SIGHT
    seeing = WaypointNavigator(Still("full"))
    assert seeing.planner.margin == 0.1 and seeing.sight_inflation == SIGHT_INFLATION
    assert WaypointNavigator(Still("ga3c"), sight_inflation=1.1).sight_inflation == 1.1


def test_cached_plan_path_plans_once_per_map_start_goal_and_clearance(monkeypatch):
    world = Map(box(0, 0, 10, 2).union(box(8, 0, 10, 10)), "test")
    calls = []
    real = global_planner.plan_path
    monkeypatch.setattr(global_planner, "plan_path", lambda *a: calls.append(a) or real(*a))
    a = cached_plan_path(world, np.array([1.0, 1.0]), np.array([9.0, 9.0]), 0.6)
    b = cached_plan_path(world, np.array([1.0, 1.0]), np.array([9.0, 9.0]), 0.6)
    np.testing.assert_array_equal(a, b)
    b[0] = -1.0  # callers get copies
    assert cached_plan_path(world, np.array([1.0, 1.0]), np.array([9.0, 9.0]), 0.6)[0, 0] == 1.0
    cached_plan_path(world, np.array([1.0, 1.0]), np.array([9.0, 9.0]), 0.7)
    assert len(calls) == 2
