"""Evaluation rollouts: seeds, batching independence, collision counting, intervals, the command."""

from __future__ import annotations

import argparse
import json
import math

import pytest

from marl_evo.commands.evaluate import add_parser
from marl_evo.config import EnvConfig
from marl_evo.evaluation.rollout import (
    EpisodeRecord,
    evaluate,
    mean_interval,
    run_episodes,
    summarize,
    wilson_interval,
)

TINY = EnvConfig(
    map_family="empty", arena_size=8.0, pedestrian_number=4, pedestrian_policy=0.0, lidar_beams=36,
    max_neighbours=3, goal_distance_min=3.0, goal_distance_max=5.0, time_limit=8.0,
)


def test_wilson_and_t_intervals():
    low, high = wilson_interval(65, 100)
    assert low == pytest.approx(0.5525, abs=1e-3) and high == pytest.approx(0.7364, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    m, lo, hi = mean_interval([1.0, 2.0, 3.0, 4.0])
    assert m == 2.5 and lo == pytest.approx(2.5 - 3.182446 * 1.2909944 / 2, rel=1e-5) and hi - m == pytest.approx(m - lo)
    assert mean_interval([3.0]) == (3.0, 3.0, 3.0)


def test_summary_counts():
    records = [
        EpisodeRecord(0, True, 30, 0, 0, 1.0),
        EpisodeRecord(1, True, 40, 1, 0, 0.75),
        EpisodeRecord(2, False, 40, 0, 2, -1.0),
    ]
    s = summarize(records)
    assert s["episodes"] == 3
    assert s["success"]["count"] == 1 and s["reached"]["count"] == 2 and s["timeout"]["count"] == 1
    assert s["any_collision"]["count"] == 2 and s["any_wall_collision"]["count"] == 1
    assert s["pedestrian_collisions_per_episode"]["mean"] == pytest.approx(2 / 3)
    assert s["steps_to_goal"]["mean"] == 35


def test_seeds_and_batch_size_do_not_change_results():
    one = run_episodes(TINY, "straight", 5, seed=10, num_envs=1, map_pool=2)
    many = run_episodes(TINY, "straight", 5, seed=10, num_envs=3, map_pool=2)
    assert [r.seed for r in one] == [10, 11, 12, 13, 14]
    assert one == many
    assert run_episodes(TINY, "straight", 2, seed=11, map_pool=2) == many[1:3]


def test_collisions_are_counted_and_episodes_go_on():
    crowded = TINY.replace(pedestrian_number=12, arena_size=6.0, goal_distance_min=3.0, goal_distance_max=4.0)
    records = run_episodes(crowded, "straight", 8, seed=0, num_envs=8, map_pool=2)
    hit = [r for r in records if r.pedestrian_collisions > 0]
    assert hit, "a blind straight-line robot among 12 walkers should hit someone"
    assert any(r.reached for r in hit)  # a collision does not end an evaluation episode
    assert all(not r.success for r in hit)
    static = run_episodes(crowded.replace(pedestrian_number=0), "static", 2, seed=0, map_pool=2)
    assert all(r.timeout and r.steps == crowded.max_steps for r in static)


def test_policy_driven_pedestrians(ga3c_prefix):
    spec = f"ga3c-cadrl:{ga3c_prefix}"
    report = evaluate(TINY, spec, 3, seed=0, pedestrian_policy=spec, num_envs=3, map_pool=2)
    assert report["pedestrian_policy"] == spec and report["summary"]["episodes"] == 3
    assert report["config"]["end_on_collision"] is False
    straight_peds = run_episodes(TINY, "straight", 2, seed=0, pedestrian_policy="straight", map_pool=2)
    assert len(straight_peds) == 2


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown policy spec"):
        run_episodes(TINY, "nope", 2)
    with pytest.raises(ValueError, match="episodes"):
        run_episodes(TINY, "straight", 0)
    with pytest.raises(ValueError, match="seed"):
        run_episodes(TINY, "straight", 1, seed=-1)


def test_evaluate_command(tmp_path, capsys):
    config = tmp_path / "tiny.toml"
    TINY.to_toml(config)
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "report.json"
    args = parser.parse_args(["evaluate", "--policy", "straight", "--config", str(config), "--episodes", "3",
                              "--seed", "5", "--json", str(out), "--num-envs", "2", "--map-pool", "2"])
    assert args.func(args) == 0
    report = json.loads(out.read_text())
    assert report["seeds"] == [5, 7] and [e["seed"] for e in report["episodes"]] == [5, 6, 7]
    assert set(report["summary"]) >= {"success", "reached", "timeout", "any_collision", "perfscore"}
    assert "success (no collision)" in capsys.readouterr().out
    bad = parser.parse_args(["evaluate", "--policy", "nope", "--config", str(config), "--json", str(tmp_path / "x.json")])
    with pytest.raises(ValueError, match="unknown policy spec 'nope'"):
        bad.func(bad)
    assert not (tmp_path / "x.json").exists()
