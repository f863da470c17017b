"""Scoring a config some of whose seeds cannot place the crowd apart (one small room, 24 walkers):
those seeds are replaced by the next ones after the block, in order, and scoring does not fail."""

from __future__ import annotations

import pytest

from marl_evo.config import paper_ranges
from marl_evo.curriculum import PolicyScorer
from marl_evo.curriculum.scorer import placeable_seeds
from marl_evo.world.placement import PlacementError
from marl_evo.world.scenario import build_scenario

CROWDED = paper_ranges().base.replace(
    room_number=1, room_size=0.5004229768435964, corridor_width=0.7224306626010872, convexity=4.0,
    pedestrian_number=24, pedestrian_speed=1.09, pedestrian_policy=0.359, lidar_beams=36, time_limit=3.0,
)
SEEDS = list(range(2**31 + 5, 2**31 + 8))  # the middle one cannot place the crowd apart


def test_unplaceable_seeds_are_replaced_in_order():
    failing = []
    for s in SEEDS:
        try:
            build_scenario(CROWDED, s, map_pool=8)
        except PlacementError:
            failing.append(s)
    assert failing  # the config is one where some seeds fail
    got = placeable_seeds(CROWDED, SEEDS, map_pool=8)
    assert len(got) == len(SEEDS) == len(set(got))
    assert [a for a, b in zip(got, SEEDS) if a == b] == [s for s in SEEDS if s not in failing]
    assert all(s > max(SEEDS) for s in got if s not in SEEDS)
    assert placeable_seeds(CROWDED.replace(pedestrian_number=10), SEEDS[:3]) == SEEDS[:3]


def test_scoring_a_crowded_config_gives_every_episode():
    out = PolicyScorer("straight", workers=0, map_pool=8)([CROWDED], len(SEEDS), seed=SEEDS[0])
    assert len(out[0]) == len(SEEDS) and all(o.length > 0 for o in out[0])
    with pytest.raises(ValueError, match="expected a positive integer"):
        PolicyScorer("straight")([CROWDED], 0, seed=0)
