"""PerfScore: every case of the paper's formula, with values worked out by hand."""

import math

import numpy as np
import pytest

from marl_evo.config import PerfScoreConfig
from marl_evo.reward import pedestrian_term, perfscore_step


def score(reached=False, wall=False, cd=math.inf, progress=0.0, config=None):
    s = perfscore_step(np.array([reached]), np.array([wall]), np.array([cd]), np.array([progress]), config)
    return s


def test_goal_reached_gives_one():
    s = score(reached=True)
    assert s.goal[0] == 1.0 and s.perfscore[0] == 1.0


def test_wall_collision_gives_minus_quarter():
    s = score(wall=True)
    assert s.wall[0] == -0.25 and s.perfscore[0] == -0.25


@pytest.mark.parametrize(
    "cd, expected",
    [
        (0.3, 0.0),  # at the threshold: -(1 - e^0) = 0
        (0.2, -(1 - math.exp(-0.1))),  # -0.09516258...
        (0.0, -(1 - math.exp(-0.3))),  # touching: -0.25918178...
        (-0.2, -(1 - math.exp(-0.5))),  # overlapping: -0.39346934...
        (0.31, 0.0),
        (5.0, 0.0),
        (math.inf, 0.0),
    ],
)
def test_pedestrian_proximity(cd, expected):
    assert score(cd=cd).pedestrian[0] == pytest.approx(expected, abs=1e-12)


def test_hand_values():
    assert pedestrian_term(np.array([0.2]), 0.3)[0] == pytest.approx(-0.0951625819640404, abs=1e-12)
    assert pedestrian_term(np.array([0.0]), 0.3)[0] == pytest.approx(-0.2591817793182821, abs=1e-12)


def test_otherwise_zero():
    s = score(cd=1.0)
    assert s.perfscore[0] == 0.0


def test_terms_add_and_shaping_is_separate():
    cfg = PerfScoreConfig(progress_weight=0.5)
    s = score(reached=True, wall=True, cd=0.1, progress=0.4, config=cfg)
    ped = -(1 - math.exp(-0.2))
    assert s.perfscore[0] == pytest.approx(1.0 - 0.25 + ped)
    assert s.progress[0] == pytest.approx(0.2)
    assert s.reward[0] == pytest.approx(1.0 - 0.25 + ped + 0.2)


def test_config_changes_terms():
    cfg = PerfScoreConfig(goal=2.0, wall_penalty=0.5, pedestrian_distance=0.5)
    s = score(reached=True, wall=True, cd=0.4, config=cfg)
    assert s.goal[0] == 2.0 and s.wall[0] == -0.5
    assert s.pedestrian[0] == pytest.approx(-(1 - math.exp(-0.1)))


@pytest.mark.parametrize(("cd", "expected"), [(-0.01, -2.0), (0.0, 0.0), (0.2, 0.0), (np.inf, 0.0)])
def test_collision_shaping_only_while_overlapping(cd, expected):
    cfg = PerfScoreConfig(collision_penalty=2.0)
    s = score(cd=cd, config=cfg)
    assert s.collision[0] == expected
    assert s.reward[0] == pytest.approx(s.perfscore[0] + expected)  # shaping, not part of PerfScore
    assert score(cd=cd).collision[0] == 0.0  # off by default


def test_collision_event_penalty_once_per_event():
    cfg = PerfScoreConfig(collision_event_penalty=3.0)
    s = perfscore_step(np.array([False, False]), np.array([True, True]), np.array([1.0, 1.0]), np.zeros(2), cfg,
                       collision_event=np.array([True, False]))
    assert s.collision.tolist() == [-3.0, 0.0]  # only the agent whose event is on this step
    assert s.perfscore.tolist() == [-0.25, -0.25]  # shaping, not part of PerfScore
    assert score(wall=True, config=cfg).collision[0] == 0.0  # no event given: no penalty
    assert "collision_event_penalty" not in __import__("marl_evo.config", fromlist=["EnvConfig"]).EnvConfig().to_dict()["reward"]


def test_a_later_field_at_its_default_leaves_reprs_and_dicts_as_before():
    """Stored results are keyed by configs' reprs and dicts: a field added later changes neither at its default."""
    from marl_evo.config import EnvConfig

    assert repr(PerfScoreConfig()) == ("PerfScoreConfig(goal=1.0, wall_penalty=0.25, pedestrian_distance=0.3, "
                                       "progress_weight=0.0, collision_penalty=0.0)")
    assert "collision_event_penalty=2.0" in repr(PerfScoreConfig(collision_event_penalty=2.0))
    assert "collision_event_penalty" not in repr(EnvConfig())
    assert EnvConfig.from_dict(EnvConfig().to_dict()) == EnvConfig()
