"""The paper's experiment suites: the suite files, their runs, and `marl-evo experiment --quick`."""

from __future__ import annotations

import json

import pytest

from marl_evo.cli import main
from marl_evo.evaluation.suites import SUITE_NAMES, load_suite, run_suite


@pytest.mark.parametrize("name", SUITE_NAMES)
def test_suite_files_load(name):
    suite = load_suite(name)
    assert suite.name == name and suite.runs >= 100 and suite.cells
    for cell in suite.cells:
        if suite.goals > 1:
            assert len(cell.paper) == suite.goals
        else:
            assert len(cell.paper) == len(suite.paper_methods)


def test_static_suite_is_the_papers_ten_maps():
    suite = load_suite("static")
    cells = [(c.config.room_number, c.config.convexity) for c in suite.cells]
    assert cells == [(4, 1.0), (4, 2.0), (4, 3.0), (4, 4.0), (4, float("inf"))] + [(n, 1.0) for n in range(5, 10)]
    assert all(c.config.pedestrian_number == 0 for c in suite.cells)


def test_bad_suite_files_are_refused(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nrunz = 3\n[[cells]]\nname = "a"\n')
    with pytest.raises(ValueError, match="runz"):
        load_suite(bad)
    bad.write_text('name = "x"\nstart = "somewhere"\n[[cells]]\nname = "a"\n')
    with pytest.raises(ValueError, match="start"):
        load_suite(bad)
    bad.write_text('name = "x"\n[[cells]]\nname = "a"\nconfig = { room_number = 99 }\n')
    with pytest.raises(ValueError, match="room_number"):
        load_suite(bad)
    with pytest.raises(ValueError, match="no such file"):
        load_suite("nowhere")


def test_longest_path_runs_share_the_path_and_stretch_the_time_limit():
    suite = load_suite("static")
    result = run_suite(suite, ["straight"], quick=True)
    (row,) = result["rows"]
    assert row["path_length"] > 20.0
    assert row["time_limit"] >= 1.5 * row["path_length"]  # 30 s cannot fit the path: the limit says so
    runs = row["policies"]["straight"]["runs"]
    assert [r["seed"] for r in runs] == [0, 1]
    example = row["policies"]["straight"]["example"]
    assert len(example["robot"]) == runs[0]["steps"] + 1


def test_fixed_goals_keep_start_and_goal_across_runs():
    suite = load_suite("complex")
    result = run_suite(suite, ["wp+mpc"], quick=True)
    rows = result["rows"]
    assert [r["goal"] for r in rows] == [0, 1, 2]
    assert all(r["paper"] and len(r["paper"]) == 4 for r in rows)
    from marl_evo.evaluation.suite_report import to_markdown

    pooled = next(line for line in to_markdown(result).splitlines() if line.startswith("| **all**"))  # all runs of the three goals, the paper's mean beside them
    k = sum(r["policies"]["wp+mpc"]["summary"]["success"]["count"] for r in rows)
    assert pooled.startswith("| **all** |") and f"**{100 * k / 6:.0f}%**" in pooled
    papers = [sum(r["paper"][m] for r in rows) / 3 for m in range(4)]
    assert pooled.endswith(" | ".join(f"{100 * v:.0f}%" for v in papers) + " |")


def test_experiment_quick_writes_the_tables(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "dynamic", "--policies", "straight,wp+straight", "--out", str(out), "--quick",
                 "--no-progress"]) == 0
    data = json.loads((out / "dynamic.json").read_text())
    assert data["quick"] and data["policies"] == ["straight", "wp+straight"]
    assert (out / "dynamic.md").read_text().count("paper WP+") == 3
    assert (out / "dynamic.png").stat().st_size > 0 and (out / "dynamic-examples.png").stat().st_size > 0
    assert "20 pedestrians" in capsys.readouterr().out


def test_experiment_refuses_a_bad_spec(tmp_path, capsys):
    assert main(["experiment", "static", "--policies", "wp+no_such", "--out", str(tmp_path), "--quick"]) != 0
    assert "no_such" in capsys.readouterr().err
    assert not (tmp_path / "static.json").exists()
