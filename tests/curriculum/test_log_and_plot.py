"""curriculum.jsonl (append, truncate on resume, strict JSON) and `marl-evo curriculum-plot`."""

from __future__ import annotations

import json

import pytest
from curriculum_helpers import SyntheticLearner, run

from marl_evo.cli import main
from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum import CurriculumLog, make_curriculum, paper_ranking, read_log


def write_run(folder, config, iterations=40, seed=0):
    learner = SyntheticLearner(dict(paper_ranking().differences), skill0=0.3, rate=4e-6, seed=seed)
    cur = make_curriculum(config, seed=seed)
    log = CurriculumLog(folder / "curriculum.jsonl")
    for rec in run(cur, learner, iterations, envs=24):
        log.append(rec)
    return cur, log


def test_log_is_strict_json_and_truncates_to_a_checkpoint(tmp_path):
    cur, log = write_run(tmp_path, {"name": "ect", "ranking": "paper", "window": 20})
    lines = log.path.read_text().splitlines()
    assert len(lines) == cur.records == 41
    first = json.loads(lines[0])  # strict JSON: convexity inf is the string "inf"
    assert first["step"] == 0 and first["target"] == "room_number"
    records = read_log(tmp_path)
    assert records[-1]["values"]["convexity"] in (1, 2, 3, 4, float("inf"))
    with log.path.open("a") as fh:  # a killed run: a torn line after the checkpoint's records
        fh.write('{"step": 12')
    log.truncate(30)
    assert log.path.read_text().splitlines() == lines[:30]
    with pytest.raises(ValueError, match="expects 31"):
        log.truncate(31)


@pytest.mark.parametrize("name", ["ect", "population"])
def test_curriculum_plot_writes_a_png(tmp_path, name, capsys):
    options = {"ect": {"ranking": "paper", "window": 20},
               "population": {"ranking": "paper", "size": 6, "generation_every": 2, "rerank_every": 0}}[name]
    write_run(tmp_path, {"name": name, **options}, iterations=60)
    assert main(["curriculum-plot", str(tmp_path)]) == 0
    png = tmp_path / "curriculum.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert str(png) in capsys.readouterr().out


def test_curriculum_plot_without_a_log_fails_clearly(tmp_path, capsys):
    assert main(["curriculum-plot", str(tmp_path)]) == 2
    assert "curriculum log not found" in capsys.readouterr().err


def test_levels_in_records_cover_every_variable(tmp_path):
    write_run(tmp_path, {"name": "learnability", "refresh_every": 3, "candidates": 8, "top_k": 3})
    refreshes = [r for r in read_log(tmp_path) if r["event"] == "refresh"]
    assert refreshes and all(set(r["levels"]) == set(DESIGN_VARIABLES) for r in refreshes)
    assert all(len(r["scored"]) == 8 for r in refreshes)
