"""`marl-evo breakdown`: success by one config variable, beside the ceiling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from marl_evo.cli import main
from marl_evo.evaluation.breakdown import MAX_DISTINCT, breakdown, format_breakdown
from marl_evo.stats import wilson_interval


def _report(rng: np.random.Generator, configs: int, episodes: int, *, ceiling: bool = True, policy: str = "p") -> dict:
    runs = []
    for k in range(configs):
        config = {"room_number": int(rng.integers(0, 5)), "pedestrian_speed": float(rng.uniform(1, 2)),
                  "convexity": "inf" if k % 3 == 0 else float(rng.integers(1, 5)), "map_family": "rooms"}
        eps = []
        for s in range(episodes):
            solvable = bool(rng.random() < 0.8)
            success = solvable and bool(rng.random() < 0.5)  # a success falls on a solvable episode only
            ep = {"seed": 100 + s, "success": success, "reached": success or bool(rng.random() < 0.5),
                  "pedestrian_collisions": int(not success and rng.random() < 0.7), "wall_collisions": 0}
            if ceiling:
                ep["solvable"] = solvable
            eps.append(ep)
        runs.append({"config_file": f"c{k}", "config": config, "episodes": eps})
    return {"policy": policy, "runs": runs}


@pytest.mark.parametrize("seed", range(8))
def test_rows_partition_the_episodes_and_count_them_exactly(seed):
    rng = np.random.default_rng(seed)
    report = _report(rng, configs=30, episodes=3)
    for variable in ("room_number", "pedestrian_speed", "convexity"):
        result = breakdown([report], variable, bins=3)
        rows = result["rows"]
        assert sum(r["configs"] for r in rows) == 30 and sum(r["episodes"] for r in rows) == 90
        assert len(rows) <= (MAX_DISTINCT if variable != "pedestrian_speed" else 3)
        total_wins = 0
        for row in rows:
            p = row["policies"]["p"]
            wins = round(p["success"] * row["episodes"])
            total_wins += wins
            assert (p["low"], p["high"]) == pytest.approx(wilson_interval(wins, row["episodes"]))
            assert p["success"] <= row["ceiling"] + 1e-12  # successes fall on solvable episodes only
            assert p["of_ceiling"] is None or 0.0 <= p["of_ceiling"] <= 1.0
        all_eps = [ep for run in report["runs"] for ep in run["episodes"]]
        assert total_wins == sum(ep["success"] for ep in all_eps)
    # a value per row for a variable of few values, in order; quantile bins of about equal configs otherwise
    rooms = breakdown([report], "room_number")["rows"]
    assert [r["value"] for r in rooms] == sorted((r["value"] for r in rooms), key=int)
    speeds = breakdown([report], "pedestrian_speed", bins=3)["rows"]
    assert [r["configs"] for r in speeds] == [10, 10, 10] and speeds[-1]["value"].endswith("]")
    assert breakdown([report], "convexity")["rows"][-1]["value"] == "inf"


def test_several_reports_of_the_same_episodes_side_by_side_and_other_episodes_refused():
    rng = np.random.default_rng(1)
    a = _report(rng, 12, 2, policy="a")
    b = json.loads(json.dumps(a))
    b["policy"] = "b"
    for run in b["runs"]:
        for ep in run["episodes"]:
            ep["success"] = False
    result = breakdown([a, b], "room_number")
    assert result["policies"] == ["a", "b"]
    assert all(r["policies"]["b"]["success"] == 0.0 for r in result["rows"])
    text = format_breakdown(result)
    assert text.splitlines()[0].startswith("| room_number | configs | episodes | ceiling | a: success [95%]")
    other = _report(np.random.default_rng(2), 11, 2)
    with pytest.raises(ValueError, match="reports 1 and 2 are not of the same episodes"):
        breakdown([a, other], "room_number")
    with pytest.raises(ValueError, match=r"variable 'map_family': expected one of \['convexity', 'pedestrian_speed', 'room_number'\]"):
        breakdown([a], "map_family")
    no_ceiling = _report(np.random.default_rng(3), 6, 2, ceiling=False)
    plain = breakdown([no_ceiling], "room_number")
    assert not plain["ceiling"] and all(r["ceiling"] is None for r in plain["rows"])
    assert "ceiling" not in format_breakdown(plain)
    with pytest.raises(ValueError, match="single config"):
        breakdown([{"policy": "x", "episodes": []}], "room_number")


def test_command_on_a_real_report(tmp_path, capsys):
    configs = []
    for n in (2, 4):
        path = tmp_path / f"c{n}.toml"
        path.write_text(f'map_family = "empty"\narena_size = 8.0\npedestrian_number = {n}\npedestrian_policy = 0.0\n'
                        'goal_distance_min = 3.0\ngoal_distance_max = 5.0\ntime_limit = 4.0\n')
        configs += ["--config", str(path)]
    report = tmp_path / "r.json"
    assert main(["evaluate", "--policy", "straight", *configs, "--episodes", "3", "--no-progress", "--json", str(report)]) == 0
    capsys.readouterr()
    assert main(["breakdown", str(report), "--by", "pedestrian_number", "--markdown", str(tmp_path / "b.md"),
                 "--png", str(tmp_path / "b.png")]) == 0
    assert (tmp_path / "b.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("| 2 |", "| 4 |"))]
    data = json.loads(report.read_text())
    for line, run in zip(rows, data["runs"]):
        wins = sum(ep["success"] for ep in run["episodes"])
        assert f"| 1 | 3 | {wins / 3:.1%}" in line
    assert (tmp_path / "b.md").read_text().startswith("| pedestrian_number |")
    assert main(["breakdown", str(report), "--by", "nothing"]) == 2
    err = capsys.readouterr().err
    assert "variable 'nothing': expected one of" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
