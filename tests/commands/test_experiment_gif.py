"""`marl-evo experiment ... --gif`: an animated GIF of each cell's first run, waypoints and plan included."""

from __future__ import annotations

from pathlib import Path

from PIL import Image

from marl_evo.cli import main
from marl_evo.evaluation.suites import load_suite, run_suite

TINY = (Path(__file__).parents[1] / "data" / "tiny_suite.toml").read_text()


def test_experiment_gif_writes_one_animation_per_cell(tmp_path, capsys):
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY)
    out = tmp_path / "exp"
    assert main(["experiment", str(suite), "--policies", "straight,wp+straight", "--out", str(out), "--quick",
                 "--gif", "--no-progress"]) == 0
    (gif,) = sorted(out.glob("*.gif"))
    assert gif.name == "tiny-01-two-walkers.gif"
    with Image.open(gif) as image:
        assert image.n_frames > 2
    assert "1 GIF (" in capsys.readouterr().out


def test_recorded_example_keeps_waypoints_and_plan(tmp_path):
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY)
    result = run_suite(load_suite(suite), ["straight", "wp+straight"], quick=True, gif_spec="wp+straight", gif_size=64)
    (row,) = result["rows"]
    recorder = row["policies"]["wp+straight"]["example"]["recorder"]
    assert len(recorder.frames) == row["policies"]["wp+straight"]["runs"][0]["steps"] + 1
    assert all(f.waypoint is not None and f.plan is not None for f in recorder.frames[1:])
    assert row["policies"]["straight"]["example"]["recorder"] is None  # only the GIF's policy records
