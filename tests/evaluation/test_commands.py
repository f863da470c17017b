"""The evaluation commands: sensitivity, matrix, demo and the grown evaluate, on tiny sizes."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from evaluation_helpers import TINY, tiny_ranges

from marl_evo.commands import demo, evaluate, matrix, sensitivity


def parser():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    for module in (demo, evaluate, matrix, sensitivity):
        module.add_parser(sub)
    return p


def run(*argv):
    args = parser().parse_args(list(argv))
    return args.func(args)


def test_sensitivity_command_writes_json_markdown_png(tmp_path, capsys):
    ranges = tmp_path / "ranges.toml"
    tiny_ranges().to_toml(ranges)
    out = tmp_path / "out"
    assert run("sensitivity", "--policy", "straight", "--out", str(out), "--ranges", str(ranges), "--maps", "2",
               "--episodes", "3", "--sweep", "0", "--variables", "room_number,pedestrian_speed", "--workers", "0",
               "--num-envs", "3", "--no-progress") == 0
    data = json.loads((out / "sensitivity.json").read_text())
    assert {r["variable"] for r in data["ranking"]} == {"room_number", "pedestrian_speed"}
    assert data["protocol"]["end_on_collision"] is True and data["protocol"]["maps"] == 2
    assert (out / "sensitivity.png").exists() and "| rank |" in (out / "sensitivity.md").read_text()
    assert "wrote" in capsys.readouterr().out


def test_sensitivity_command_rejects_bad_input_before_work(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="unknown design variable"):
        run("sensitivity", "--policy", "straight", "--out", str(out), "--variables", "rooms", "--workers", "0")
    with pytest.raises(ValueError, match="unknown policy spec"):
        run("sensitivity", "--policy", "nope", "--out", str(out), "--workers", "0")
    with pytest.raises(ValueError, match="episodes"):
        run("sensitivity", "--policy", "straight", "--out", str(out), "--episodes", "0")
    assert not out.exists()


def test_matrix_command(tmp_path):
    config = tmp_path / "tiny.toml"
    TINY.to_toml(config)
    out = tmp_path / "m"
    assert run("matrix", "--robots", "straight,mpc", "--pedestrians", "static,social_force", "--config", str(config),
               "--episodes", "2", "--out", str(out), "--workers", "0", "--no-progress") == 0
    data = json.loads((out / "matrix.json").read_text())
    assert data["robots"] == ["straight", "mpc"] and len(data["cells"][0]) == 2
    assert (out / "matrix.png").exists() and (out / "matrix.md").exists()
    with pytest.raises(ValueError, match="unknown policy spec"):
        run("matrix", "--robots", "straight,missing", "--config", str(config), "--out", str(tmp_path / "bad"))
    assert not (tmp_path / "bad").exists()


def test_demo_quick(tmp_path, capsys):
    out = tmp_path / "demo"
    assert run("demo", "--out", str(out), "--quick", "--no-ga3c", "--workers", "0", "--no-progress") == 0
    for path in ("README.md", "sensitivity/sensitivity.md", "sensitivity/sensitivity.png", "matrix/matrix.png",
                 "curriculum/curriculum.png", "curriculum/curriculum.jsonl", "curriculum/policy.pt"):
        assert (out / path).exists(), path
    printed = capsys.readouterr().out
    assert f"Report: {out / 'README.md'}" in printed
    records = [json.loads(line) for line in (out / "curriculum" / "curriculum.jsonl").read_text().splitlines()]
    assert records[0]["event"] == "start" and records[-1]["generation"] >= 1  # a generation in --quick too
    assert records[-1]["step"] == demo.CURRICULUM_SIZES["quick"]["run"]["total_steps"]
    assert f"picture: {out / 'curriculum' / 'curriculum.png'}" in printed and "mean levels" in printed
    assert "curriculum.png" in (out / "README.md").read_text()
    # a rerun resumes: the training has nothing left to do and the log keeps its records
    assert run("demo", "--out", str(out), "--quick", "--no-ga3c", "--workers", "0", "--no-progress") == 0
    assert len((out / "curriculum" / "curriculum.jsonl").read_text().splitlines()) == len(records)
    # the demo's own wall times, first run and resumed run apart, in its index
    times = [json.loads(line) for line in (out / "demo_times.jsonl").read_text().splitlines()]
    assert [t["run"] for t in times] == ["first", "resumed"]
    assert all(t["wall_s"] >= sum(t["parts_s"].values()) - 1 for t in times)
    index = (out / "README.md").read_text()
    assert "| first (--quick) |" in index and "| resumed (--quick) |" in index


def test_evaluate_several_configs_with_trajectories(tmp_path, capsys):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    TINY.to_toml(a)
    TINY.replace(pedestrian_number=2).to_toml(b)
    report, traj, md = tmp_path / "r.json", tmp_path / "t.npz", tmp_path / "r.md"
    assert run("evaluate", "--policy", "straight", "--config", str(a), "--config", str(b), "--episodes", "2",
               "--maps", "2", "--json", str(report), "--trajectories", str(traj), "--markdown", str(md)) == 0
    data = json.loads(report.read_text())
    assert len(data["runs"]) == 2 and data["summary"]["episodes"] == 4
    assert data["runs"][1]["config"]["pedestrian_number"] == 2
    assert {"time_to_goal", "path_length", "near_time", "min_dynamic_clearance"} <= set(data["summary"])
    arrays = np.load(traj)
    assert arrays["c1_s0_positions"].shape[1:] == (3, 2)
    assert "time to goal" in capsys.readouterr().out and md.read_text().startswith("# Evaluation")
    # the same records without trajectories, through the plan (two workers)
    report2 = tmp_path / "r2.json"
    assert run("evaluate", "--policy", "straight", "--config", str(a), "--config", str(b), "--episodes", "2",
               "--maps", "2", "--json", str(report2), "--workers", "2") == 0
    again = json.loads(report2.read_text())
    assert again["runs"] == data["runs"]
