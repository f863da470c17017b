import math
from pathlib import Path

import pytest

from marl_evo.config import (
    DESIGN_VARIABLES,
    EnvConfig,
    PerfScoreConfig,
    VariableRanges,
    default_ranges_path,
    paper_ranges,
)

REPO = Path(__file__).resolve().parents[1]


def test_defaults_and_round_trip(tmp_path):
    cfg = EnvConfig(room_number=3, convexity=math.inf, reward=PerfScoreConfig(progress_weight=0.1))
    path = tmp_path / "env.toml"
    cfg.to_toml(path)
    assert EnvConfig.from_toml(path) == cfg
    assert cfg.max_steps == 150
    assert list(cfg.variables()) == list(DESIGN_VARIABLES)


def test_installed_ranges_match_the_scenario_file():
    assert default_ranges_path().read_text() == (REPO / "envs" / "paper_training.toml").read_text()


def test_paper_ranges_ends_and_moderate():
    r = paper_ranges()
    easy, mid, hard = r.easiest(), r.moderate(), r.hardest()
    assert (easy.room_number, mid.room_number, hard.room_number) == (0, 2, 4)
    assert (easy.room_size, hard.room_size) == (1.0, 0.5)
    assert (easy.corridor_width, hard.corridor_width) == (1.0, 0.5)
    assert (easy.convexity, mid.convexity, hard.convexity) == (1.0, 3.0, math.inf)
    assert (easy.pedestrian_number, mid.pedestrian_number, hard.pedestrian_number) == (10, 14, 18)
    assert (easy.pedestrian_speed, mid.pedestrian_speed, hard.pedestrian_speed) == (1.0, 1.5, 2.0)
    assert (easy.pedestrian_policy, hard.pedestrian_policy) == (0.0, 0.8)
    assert mid.pedestrian_policy == pytest.approx(0.4)


def test_grids():
    r = paper_ranges()
    assert r.grid("room_number", 5) == [0, 1, 2, 3, 4]
    assert r.grid("pedestrian_speed", 3) == [1.0, 1.5, 2.0]
    assert r.grid("convexity", 5) == [1, 2, 3, 4, math.inf]
    assert r.grid("convexity", 3) == [1, 3, math.inf]
    assert r["room_number"].steps() == [0, 1, 2, 3, 4]
    assert r["pedestrian_number"].steps() == list(range(10, 19))
    sweep = r.sweep("room_size", 5)
    assert [c.room_size for c in sweep] == [1.0, 0.875, 0.75, 0.625, 0.5]
    assert all(c.room_number == 2 for c in sweep)
    with pytest.raises(ValueError, match="unknown design variable 'rooms'"):
        r.grid("rooms", 3)


def test_ranges_round_trip(tmp_path):
    r = paper_ranges()
    r.to_toml(tmp_path / "r.toml")
    assert VariableRanges.from_toml(tmp_path / "r.toml") == r


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"room_number": -1}, r"EnvConfig.room_number = -1: expected an integer in \[0, 16\]"),
        ({"room_number": 2.5}, r"room_number = 2.5"),
        ({"convexity": 2.5}, r"EnvConfig.convexity = 2.5: expected a whole number >= 1"),
        ({"convexity": 0}, r"convexity = 0"),
        ({"pedestrian_speed": math.nan}, r"EnvConfig.pedestrian_speed = nan"),
        ({"pedestrian_speed": math.inf}, r"pedestrian_speed = inf"),
        ({"pedestrian_policy": 1.5}, r"pedestrian_policy = 1.5: expected a number in \[0, 1\]"),
        ({"room_size": "big"}, r"room_size = 'big'.*got str"),
        ({"lidar_beams": True}, r"lidar_beams = True"),
        ({"dt": 0.0}, r"dt = 0.0: expected a number in \(0, 1\]"),
        ({"map_family": "moon"}, r"map_family = 'moon': expected one of \[.*'rooms'"),
        ({"pedestrian_radius_min": 0.6}, r"pedestrian_radius_min = 0.6 exceeds"),
        ({"end_on_collision": 1}, r"end_on_collision"),
        ({"initial_heading": "north"}, r"initial_heading = 'north': expected one of \['random', 'goal'\]"),
    ],
)
def test_bad_values_name_field_value_and_allowed(changes, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(**changes)


def test_unknown_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("room_number = 2\nroom_count = 3\n")
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['room_count'\]; allowed keys: \['room_number'"):
        EnvConfig.from_toml(path)
    with pytest.raises(ValueError, match="unknown key"):
        EnvConfig.from_dict({"reward": {"goal_bonus": 2}})


def test_toml_that_does_not_parse(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("room_number = = 2\n")
    with pytest.raises(ValueError, match="broken.toml is not valid TOML"):
        EnvConfig.from_toml(path)
    with pytest.raises(ValueError, match="config file not found"):
        EnvConfig.from_toml(tmp_path / "missing.toml")


def test_bad_ranges(tmp_path):
    text = (REPO / "envs" / "paper_training.toml").read_text()
    path = tmp_path / "r.toml"
    path.write_text(text.replace("hardest = 4\n", "hardest = 40\n", 1))
    with pytest.raises(ValueError, match="room_number = 40"):
        VariableRanges.from_toml(path)
    path.write_text(text + "\n[ranges.room_count]\neasiest = 1\nhardest = 2\n")
    with pytest.raises(ValueError, match="unknown variable"):
        VariableRanges.from_toml(path)


def test_frozen():
    cfg = EnvConfig()
    with pytest.raises(AttributeError):
        cfg.room_number = 3  # type: ignore[misc]
    with pytest.raises(ValueError, match="no field"):
        cfg.replace(rooms=3)


def test_sample_draws_every_variable_in_its_range():
    import numpy as np

    r = paper_ranges()
    rng = np.random.default_rng(0)
    configs = [r.sample(rng) for _ in range(200)]
    assert {c.convexity for c in configs} == {1.0, 2.0, 3.0, 4.0, math.inf}
    assert {c.room_number for c in configs} == {0, 1, 2, 3, 4}
    assert all(0.5 <= c.room_size <= 1.0 and 0.0 <= c.pedestrian_policy <= 0.8 for c in configs)
    assert r.sample(np.random.default_rng(1)) == r.sample(np.random.default_rng(1))
