"""Per-episode metrics of batched rollouts: terms, times, paths, clearances, trajectories, map choice."""

from __future__ import annotations

import math

import numpy as np
import pytest
from evaluation_helpers import TINY

from marl_evo.evaluation.rollout import NEAR_DISTANCE, EpisodeRecord, run_seeds, summarize
from marl_evo.world.scenario import _cached_map, build_scenario

CROWDED = TINY.replace(pedestrian_number=8, arena_size=6.0, goal_distance_min=3.0, goal_distance_max=4.0)


def test_metrics_are_consistent():
    records = run_seeds(CROWDED, "straight", list(range(6)), num_envs=3, map_pool=2, record_trajectories=True)
    dt = CROWDED.dt
    for r in records:
        assert r.goal_term + r.wall_term + r.pedestrian_term == pytest.approx(r.perfscore, abs=1e-9)
        assert r.goal_term == (1.0 if r.reached else 0.0)
        assert (r.time_to_goal is not None) == r.reached
        if r.reached:
            assert r.time_to_goal == pytest.approx(r.steps * dt)
        assert 0.0 <= r.path_length <= CROWDED.robot_speed * dt * r.steps + 1e-9
        assert 0.0 <= r.near_time <= r.steps * dt + 1e-9
        if r.pedestrian_collisions:
            assert r.min_dynamic_clearance < 0 and r.near_time > 0
        assert r.min_dynamic_clearance <= NEAR_DISTANCE or r.near_time == 0.0
        t = r.trajectory
        assert t.positions.shape == (r.steps + 1, 1 + CROWDED.pedestrian_number, 2)
        walked = np.hypot(*np.diff(t.positions[:, 0], axis=0).T).sum()
        assert walked == pytest.approx(r.path_length, rel=1e-9, abs=1e-9)
        assert t.controllers[0].startswith("straight") and len(t.radius) == t.positions.shape[1]
    assert any(r.pedestrian_collisions for r in records)
    s = summarize(records)
    for key in ("time_to_goal", "path_length", "goal_term", "wall_term", "pedestrian_term",
                "min_static_clearance", "min_dynamic_clearance", "near_time", "collisions_per_episode"):
        assert key in s
    assert s["min_dynamic_clearance"]["min"] == min(r.min_dynamic_clearance for r in records)


def test_records_round_trip_and_ignore_trajectories():
    (r,) = run_seeds(TINY.replace(pedestrian_number=0), "straight", [3], record_trajectories=True)
    assert math.isinf(r.min_dynamic_clearance)  # nobody to keep clear of
    d = r.to_dict()
    assert d["min_dynamic_clearance"] is None and "trajectory" not in d
    back = EpisodeRecord.from_dict(d)
    assert back == r and back.trajectory is None


def test_end_on_collision_gives_a_prefix_of_the_full_episode():
    seeds = list(range(8))
    full = run_seeds(CROWDED, "straight", seeds, num_envs=4, map_pool=2)
    short = run_seeds(CROWDED, "straight", seeds, num_envs=4, map_pool=2, end_on_collision=True)
    assert any(f.collisions for f in full)
    for f, s in zip(full, short):
        assert s.steps <= f.steps
        if f.collisions == 0:
            assert s == f
        else:
            assert 1 <= s.collisions <= 2 and not s.success  # ended on the step of the first collision event


def test_map_indices_pick_the_map():
    seeds, maps = [5, 6, 7], [2, 0, 2]
    records = run_seeds(TINY, "straight", seeds, map_indices=maps, num_envs=2)
    assert [r.map_index for r in records] == maps
    scenario = build_scenario(TINY, 6, map_index=0)
    assert scenario.map is _cached_map(TINY, 0)
    alone = run_seeds(TINY, "straight", [7], map_indices=[2])
    assert alone[0] == records[2]
    with pytest.raises(ValueError, match="map_indices"):
        run_seeds(TINY, "straight", [1, 2], map_indices=[0])
    with pytest.raises(ValueError, match="distinct"):
        run_seeds(TINY, "straight", [1, 1])
