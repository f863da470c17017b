"""Sensitivity rankings side by side: the table, the figure, the command, and a protocol mismatch."""

from __future__ import annotations

from dataclasses import replace

import pytest
from evaluation_helpers import tiny_ranges

from marl_evo.cli import main
from marl_evo.evaluation.plan import Protocol
from marl_evo.evaluation.sensitivity import run_sensitivity, write_report
from marl_evo.evaluation.sensitivity_compare import _abs_interval, compare_markdown, load_result

VARIABLES = ["room_number", "pedestrian_number"]
PROTOCOL = Protocol(episodes=6, maps=3, end_on_collision=True, num_envs=6, chunk_episodes=4)


@pytest.fixture(scope="module")
def two_results():
    return [run_sensitivity(spec, ranges=tiny_ranges(), variables=VARIABLES, protocol=PROTOCOL, sweep=0, workers=0)
            for spec in ("straight", "static")]


def test_gap_interval_of_a_signed_difference():
    assert _abs_interval(0.5, 0.4, 0.6) == (0.4, 0.6)
    assert _abs_interval(-0.5, -0.6, -0.4) == (0.4, 0.6)
    assert _abs_interval(0.1, -0.2, 0.3) == (0.0, 0.3)


def test_table_lists_every_variable_for_every_policy(two_results):
    text = compare_markdown(two_results, ["A", "B"])
    rows = [line for line in text.splitlines() if line.startswith(("| room_number", "| pedestrian_number"))]
    assert len(rows) == 2
    first = two_results[0]
    gap = abs(first["room_number"].difference)
    row = next(r for r in rows if r.startswith("| room_number"))
    assert f"{gap:.3f} [" in row and "0.6093" in row  # our gap and the paper's figure
    assert "A: gap (rank)" in text and "B: gap (rank)" in text and "Sum of the gaps" in text
    with pytest.raises(ValueError, match="at least two"):
        compare_markdown(two_results[:1])
    other = replace(two_results[1], protocol=replace(PROTOCOL, episodes=5))
    with pytest.raises(ValueError, match="another protocol"):
        compare_markdown([two_results[0], other])


def test_command_writes_table_and_figure(two_results, tmp_path, capsys):
    dirs = []
    for i, r in enumerate(two_results):
        write_report(r, tmp_path / f"r{i}")
        dirs.append(str(tmp_path / f"r{i}"))
    assert load_result(dirs[0]).policy == "straight"
    assert main(["sensitivity-compare", *dirs, "--out", str(tmp_path / "cmp"), "--labels", "straight,static"]) == 0
    assert (tmp_path / "cmp" / "sensitivity-compare.png").stat().st_size > 0
    assert "straight: gap (rank)" in (tmp_path / "cmp" / "sensitivity-compare.md").read_text()
    assert main(["sensitivity-compare", *dirs, "--out", str(tmp_path / "cmp"), "--labels", "one"]) == 2
    assert "--labels: 1 label(s) for 2 result(s)" in capsys.readouterr().err
