"""``marl-evo ceiling`` and ``evaluate --ceiling``: the same episodes as evaluate, kept results, errors."""

from __future__ import annotations

import json

from marl_evo.cli import main
from marl_evo.config import paper_ranges


def _config(tmp_path):
    path = tmp_path / "moderate.toml"
    paper_ranges().moderate().replace(pedestrian_number=10).to_toml(path)
    return path


def test_ceiling_command_writes_every_episode_and_keeps_them(tmp_path, capsys, monkeypatch):
    cfg = _config(tmp_path)
    out = tmp_path / "c.json"
    args = ["ceiling", "--config", str(cfg), "--episodes", "6", "--seed", "3", "--cache", str(tmp_path / "cache"),
            "--no-progress"]
    assert main(args + ["--json", str(out)]) == 0
    report = json.loads(out.read_text())
    run = report["runs"][0]
    assert [e["seed"] for e in run["episodes"]] == list(range(3, 9))
    assert run["summary"]["certified"]["count"] == sum(e["solvable"] is True for e in run["episodes"])
    assert "| " + str(cfg) in capsys.readouterr().out
    # a rerun reads the kept answers: solving anything again would fail here
    import marl_evo.oracle.store as store

    def no_solving(*a, **k):
        raise AssertionError("solved again")

    monkeypatch.setattr(store, "episode_ceilings", no_solving)
    assert main(args + ["--json", str(out)]) == 0
    assert json.loads(out.read_text())["runs"][0]["episodes"] == run["episodes"]


def test_evaluate_with_ceiling_marks_every_episode(tmp_path, capsys):
    cfg = _config(tmp_path)
    out = tmp_path / "e.json"
    assert main(["evaluate", "--policy", "straight", "--config", str(cfg), "--episodes", "5", "--ceiling",
                 "--ceiling-cache", str(tmp_path / "cache"), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert all(e["solvable"] in (True, False, None) for e in report["episodes"])
    c = report["ceiling"]
    assert c["successes_ruled_out"] == 0 and 0.0 <= c["success"] <= c["ceiling_proven"]
    assert "of the ceiling" in capsys.readouterr().out


def test_ceiling_refuses_reacting_pedestrians_in_one_line(tmp_path, capsys):
    cfg = _config(tmp_path)
    assert main(["evaluate", "--policy", "straight", "--config", str(cfg), "--episodes", "2", "--ceiling",
                 "--pedestrian-policy", "social_force"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "social_force" in err and "--ceiling" in err


def test_ceiling_rejects_bad_arguments(tmp_path, capsys):
    assert main(["ceiling", "--episodes", "0"]) == 2
    assert main(["ceiling", "--resolution", "2", "--no-progress", "--cache", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--episodes 0" in err and "resolution = 2.0" in err


def test_evaluate_on_a_study_set_with_its_ceiling(tmp_path, capsys):
    """``--set STUDY:NAME`` runs the set's configs on its seeds; the ceiling is pooled over them."""
    import re
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    body = (repo / "curricula" / "study.toml").read_text()
    for name in ("training", "ranges"):
        body = body.replace(f'{name} = "../', f'{name} = "{repo}/')
    body = body.replace('curriculum = "', f'curriculum = "{repo}/curricula/')
    body = re.sub(r"(\[test.uniform\][^\[]*?)configs = \d+", r"\1configs = 2", body)
    body = re.sub(r"(\[test.uniform\][^\[]*?)episodes = \d+", r"\1episodes = 2", body)
    study = tmp_path / "study.toml"
    study.write_text(body)
    out = tmp_path / "set.json"
    assert main(["evaluate", "--policy", "straight", "--set", f"{study}:uniform", "--ceiling",
                 "--ceiling-cache", str(tmp_path / "cache"), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["seeds"] == [600_000, 600_001] and [r["config_file"] for r in report["runs"]] == ["uniform-0", "uniform-1"]
    assert report["ceiling"]["summary"]["episodes"] == 4
    assert all(e["solvable"] in (True, False, None) for r in report["runs"] for e in r["episodes"])
    assert "ceiling (all configs)" in capsys.readouterr().out


def test_evaluate_set_argument_errors(capsys):
    assert main(["evaluate", "--policy", "straight", "--set", "curricula/study.toml:nope"]) == 2
    assert main(["evaluate", "--policy", "straight", "--set", "nocolon"]) == 2
    err = capsys.readouterr().err
    assert "no set 'nope'" in err and "expected STUDY_TOML:NAME" in err


def test_the_oracle_among_reacting_pedestrians_is_refused_before_any_episode(capsys):
    assert main(["evaluate", "--policy", "oracle", "--pedestrian-policy", "social_force", "--episodes", "2"]) == 2
    assert main(["matrix", "--robots", "wp+oracle", "--pedestrians", "static,social_force", "--episodes", "2",
                 "--out", "unused-matrix-dir"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("'social_force'" in line and "future" in line for line in err)
