"""The map benchmark runs and reports sensible rows."""

from __future__ import annotations

from marl_evo.bench import maps as bench


def test_quick_rows():
    rows = bench.rows(quick=True)
    table = {(name, unit): value for name, value, unit in rows}
    for key in [
        ("generate, training range", "maps/s"),
        ("generate, 9 rooms", "ms/map"),
        ("wall segments per map, 9 rooms", "segments"),
    ]:
        assert key in table
    assert all(value > 0 for value in table.values())
    training = table[("wall segments per map, training range", "segments")]
    assert training < table[("wall segments per map, 9 rooms", "segments")] < 400


def test_training_configs_stay_in_range():
    for cfg in bench.training_configs(50):
        assert 0 <= cfg.room_number <= 4 and 0.5 <= cfg.room_size <= 1.0 and 0.5 <= cfg.corridor_width <= 1.0
