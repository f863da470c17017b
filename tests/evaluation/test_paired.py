"""Paired differences between two evaluations of the same episodes (`marl_evo.evaluation.paired`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from marl_evo.cli import main
from marl_evo.evaluation.paired import paired_difference


def _report(success: np.ndarray, configs: int) -> dict:
    per = len(success) // configs
    runs = [{"episodes": [{"seed": s, "success": bool(success[k * per + s]), "reached": True}
                          for s in range(per)]} for k in range(configs)]
    return {"policy": "x", "runs": runs}


@pytest.mark.parametrize("seed", range(5))
def test_difference_is_the_mean_difference_and_its_interval_holds_it(seed):
    rng = np.random.default_rng(seed)
    a = rng.random(60) < 0.6
    b = rng.random(60) < 0.4
    out = paired_difference(_report(a, 20), _report(b, 20), resamples=2000)
    assert out["difference"] == pytest.approx(a.mean() - b.mean())
    assert out["low"] <= out["difference"] <= out["high"] and out["groups"] == 20
    assert out["only_a"] == int((a & ~b).sum()) and out["only_b"] == int((b & ~a).sum())
    same = paired_difference(_report(a, 20), _report(a, 20), resamples=200)
    assert same["difference"] == same["low"] == same["high"] == 0.0


def test_configs_are_resampled_together():
    """Configs won or lost by both make a config-level interval wider than an episode-level one."""
    a = np.repeat(np.arange(20) % 2 == 0, 5)  # whole configs succeed or fail
    b = np.zeros(100, bool)
    by_config = paired_difference(_report(a, 20), _report(b, 20), resamples=4000)
    by_episode = paired_difference(_report(a, 20), _report(b, 20), resamples=4000, by="episode")
    assert by_config["high"] - by_config["low"] > 1.5 * (by_episode["high"] - by_episode["low"])


def test_reports_of_other_episodes_are_refused():
    a = np.ones(20, bool)
    with pytest.raises(ValueError, match="not of the same episodes"):
        paired_difference(_report(a, 4), _report(a, 5))
    with pytest.raises(ValueError, match="outcome 'luck'"):
        paired_difference(_report(a, 4), _report(a, 4), "luck")


def test_compare_command(tmp_path, capsys):
    rng = np.random.default_rng(0)
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(_report(rng.random(30) < 0.7, 10)))
    pb.write_text(json.dumps(_report(rng.random(30) < 0.3, 10)))
    assert main(["compare", str(pa), str(pb), "--json", str(tmp_path / "d.json")]) == 0
    text = capsys.readouterr().out
    assert "| success | 30 (10) |" in text and "succeeded in A only" in text
    rows = json.loads((tmp_path / "d.json").read_text())["rows"]
    assert [r["outcome"] for r in rows] == ["success", "reached"]
    assert main(["compare", str(pa), str(tmp_path / "nope.json")]) == 2
    assert "nope.json: no such file" in capsys.readouterr().err
