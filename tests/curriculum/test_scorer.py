"""The real scorer: the same outcomes in this process and on a 2-worker local pool."""

from __future__ import annotations

from pathlib import Path

import pytest

from marl_evo.config import paper_ranges
from marl_evo.curriculum import PolicyScorer

REPO = Path(__file__).resolve().parents[2]


def tiny_configs():
    ranges = paper_ranges()
    base = {"time_limit": 5.0, "lidar_beams": 36}
    return [ranges.easiest().replace(**base), ranges.hardest().replace(**base)]


def test_scripted_policy_same_outcomes_in_process_and_on_a_pool():
    configs = tiny_configs()
    inline = PolicyScorer("straight", workers=0)
    pooled = PolicyScorer("straight", workers=2)
    a = inline(configs, 3, seed=17)
    b = pooled(configs, 3, seed=17)
    assert a == b
    assert [len(x) for x in a] == [3, 3] and all(not o.training for x in a for o in x)
    assert all(o.config == c for c, x in zip(configs, a) for o in x)
    assert inline.steps == pooled.steps == sum(o.length for x in a for o in x) > 0
    assert all(abs(o.perfscore - (o.goal_term + o.wall_term + o.pedestrian_term)) < 1e-9 for x in a for o in x)


@pytest.mark.skipif(not (REPO / "policies" / "ppo_open_arena.pt").exists(), reason="shipped policy missing")
def test_trained_policy_travels_as_its_weights():
    from marl_evo.policies import load

    policy = load(str(REPO / "policies" / "ppo_open_arena.pt"))
    configs = [c.replace(lidar_beams=360) for c in tiny_configs()[:1]]
    a = PolicyScorer(policy, workers=0)(configs, 2, seed=3)
    b = PolicyScorer(policy, workers=2)(configs, 2, seed=3)
    assert a == b
