"""Scenario prefetching: the worker's scenarios are the ones drawn locally, and a prefetching
`CrowdVecEnv` runs the same episodes as one without."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_evo.config import EnvConfig
from marl_evo.vec_env import CrowdVecEnv
from marl_evo.world.prefetch import ScenarioPrefetcher
from marl_evo.world.scenario import build_scenario

TINY = EnvConfig(
    map_family="empty", arena_size=8.0, pedestrian_number=3, pedestrian_policy=0.5, lidar_beams=36,
    max_neighbours=3, goal_distance_min=3.0, goal_distance_max=5.0, time_limit=2.0,
)


def same_scenario(a, b) -> bool:
    if (a.seed, a.key, a.map_index, a.config) != (b.seed, b.key, b.map_index, b.config):
        return False
    if not np.array_equal(a.map.walls, b.map.walls) or len(a.agents) != len(b.agents):
        return False
    for x, y in zip(a.agents, b.agents):
        if (x.controller, x.heading, x.radius, x.v_max, x.max_turn) != (y.controller, y.heading, y.radius, y.v_max, y.max_turn):
            return False
        if not (np.array_equal(x.position, y.position) and np.array_equal(x.goal, y.goal)
                and np.array_equal(x.plan.waypoints, y.plan.waypoints)):
            return False
        if (x.plan.speed, x.plan.circle_center, x.plan.circle_radius, x.plan.circle_omega) != (
                y.plan.speed, y.plan.circle_center, y.plan.circle_radius, y.plan.circle_omega):
            return False
    return True


def test_worker_scenarios_equal_local_ones():
    pf = ScenarioPrefetcher(None, map_pool=4)
    try:
        seeds = [3, 11, 2**40 + 5]
        pf.schedule(TINY, seeds)
        pf.wait(timeout=120)  # wait for the worker here; in use nothing ever waits
        for seed in seeds:
            got = pf.take(TINY, seed)
            assert got is not None and same_scenario(got, build_scenario(TINY, seed, map_pool=4))
        assert pf.take(TINY, 3) is None  # taken once
        assert pf.take(TINY.replace(pedestrian_number=2), 11) is None  # another config: not this scenario
        assert pf.hits == 3 and pf.misses == 2
    finally:
        pf.close()


def test_scheduled_pairs_come_with_their_maps_and_equal_local_ones():
    """(config, seed) pairs of many configs (a curriculum's): each scenario, its map shipped from the
    worker, equals the local one; a config seen twice reuses one map object; an unplaceable pair is
    not built (the learner redraws it locally)."""
    rooms = TINY.replace(map_family="rooms", arena_size=12.0, room_number=3)
    crowded = EnvConfig(map_family="empty", arena_size=4.0, pedestrian_number=40, goal_distance_min=1.0)
    pairs = [(rooms, 4), (TINY.replace(pedestrian_number=2), 9), (rooms, 12), (crowded, 1), (TINY, 2**41 + 3)]
    pf = ScenarioPrefetcher(None, map_pool=4)
    try:
        pf.schedule_pairs(pairs)
        pf.wait(timeout=120)
        got = {pair: pf.take(*pair) for pair in pairs}
        assert got[(crowded, 1)] is None and pf.misses == 1 and pf.hits == 4
        for (config, seed), scenario in got.items():
            if scenario is not None:
                assert same_scenario(scenario, build_scenario(config, seed, map_pool=4))
        if got[(rooms, 4)].map_index == got[(rooms, 12)].map_index:
            assert got[(rooms, 4)].map is got[(rooms, 12)].map
    finally:
        pf.close()


def test_needs_a_map_pool():
    with pytest.raises(ValueError, match="map pool"):
        ScenarioPrefetcher(None, map_pool=0)


def rollout(prefetch: bool, steps: int = 40, restore_at: int | None = None):
    env = CrowdVecEnv(TINY, 4, seed=5, map_pool=4, prefetch=prefetch)
    if prefetch:  # let the worker finish what it was given, so that episodes do come from it
        env.prefetcher.wait(timeout=120)
    gen = torch.Generator().manual_seed(0)
    out = []
    try:
        for k in range(steps):
            if k == restore_at:
                state = env.get_state()
                env.close()
                env = CrowdVecEnv(TINY, 4, seed=5, map_pool=4, prefetch=prefetch)
                env.set_state(state)
            obs, rew, done, _ = env.step(torch.rand(4, 2, generator=gen) * 2 - 1)
            out.append((obs["policy"].clone(), rew.clone(), done.clone()))
        hits = env.prefetcher.hits if env.prefetcher is not None else 0
    finally:
        env.close()
    return out, hits


def test_prefetching_changes_no_episode():
    plain, _ = rollout(False)
    fetched, hits = rollout(True)
    restored, _ = rollout(True, restore_at=17)
    for a, b, c in zip(plain, fetched, restored):
        for x, y, z in zip(a, b, c):
            assert torch.equal(x, y) and torch.equal(x, z)
    assert hits > 10  # the worker did supply episodes (2 s episodes: many resets in 40 steps)


def test_the_navigators_first_plans_made_in_the_worker_change_no_episode(monkeypatch):
    """With the navigator's waypoints in the observations, the worker also makes each robot's first plan
    of its episode (`robot_plans_ahead`) and the planner takes it (`prime`): the observations are those
    of planning everything here, with fewer plans made here."""
    from marl_evo.planning import global_planner

    rooms = TINY.replace(map_family="rooms", arena_size=12.0, room_number=3, goal_distance_min=4.0,
                         goal_distance_max=8.0, time_limit=3.0)
    runs = []
    for prefetch in (False, True):
        global_planner._paths.clear()  # every plan made again (the cache is per process)
        global_planner._maps.clear()
        made = []
        real = global_planner.plan_path
        monkeypatch.setattr(global_planner, "plan_path", lambda *a, **k: made.append(1) or real(*a, **k))
        env = CrowdVecEnv(rooms, 4, seed=3, map_pool=4, prefetch=prefetch, goal="waypoint")
        if prefetch:
            env.prefetcher.wait(timeout=120)
        gen = torch.Generator().manual_seed(3)
        try:
            obs = [env.step(torch.rand(4, 2, generator=gen) * 2 - 1)[0]["policy"].clone() for _ in range(40)]
            hits = env.prefetcher.hits if prefetch else 0
        finally:
            env.close()
        monkeypatch.setattr(global_planner, "plan_path", real)
        runs.append((obs, len(made), hits))
    (plain, made_plain, _), (fetched, made_fetched, hits) = runs
    assert all(torch.equal(a, b) for a, b in zip(plain, fetched))
    assert hits > 5 and made_fetched <= made_plain - hits // 2
