"""The sensitivity ranking: the linear fit, identical figures on every executor, resuming, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from evaluation_helpers import tiny_ranges

from marl_evo.evaluation.plan import EvalPoint, Protocol, run_chunk, run_plan
from marl_evo.evaluation.sensitivity import (
    SensitivityResult,
    fit_positions,
    linear_fit,
    run_sensitivity,
    sensitivity_points,
    to_markdown,
    write_report,
)

VARIABLES = ["room_number", "pedestrian_number"]
PROTOCOL = Protocol(episodes=6, maps=3, end_on_collision=True, num_envs=6, chunk_episodes=4)


def tiny(**kw):
    args = {"ranges": tiny_ranges(), "variables": VARIABLES, "protocol": PROTOCOL, "sweep": 3}
    args.update(kw)
    return run_sensitivity("straight", **args)


def test_linear_fit_on_known_data():
    fit = linear_fit([0, 1, 2, 3, 4], [1, 3, 5, 7, 9])
    assert (fit.slope, fit.intercept, fit.r2) == pytest.approx((2.0, 1.0, 1.0))
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    y = np.array([0.9, 0.7, 0.8, 0.4, 0.3])
    fit = linear_fit(x, y)
    slope, intercept = np.polyfit(x, y, 1)
    r2 = np.corrcoef(x, y)[0, 1] ** 2
    assert (fit.slope, fit.intercept, fit.r2) == pytest.approx((slope, intercept, r2))
    assert fit.predict(2.0) == pytest.approx(slope * 2 + intercept)
    assert linear_fit([1, 2, 3], [0.5, 0.5, 0.5]).r2 == 1.0  # flat and exactly fitted
    with pytest.raises(ValueError, match="distinct"):
        linear_fit([1, 1], [0, 1])
    with pytest.raises(ValueError, match="at least 2"):
        linear_fit([1], [1])
    assert fit_positions([1, 2, 3, 4, float("inf")]) == [1, 2, 3, 4, 5]


def test_points_share_the_moderate_config():
    points, levels = sensitivity_points("straight", tiny_ranges(), sweep=5)
    assert len(points) == 1 + 7 * 4  # every variable's middle value is the moderate config
    assert all(pairs[2][1] == "moderate" for pairs in levels.values())
    points, levels = sensitivity_points("straight", tiny_ranges(), VARIABLES, sweep=0)
    assert [v for v, _ in levels["room_number"]] == [0, 4] and len(points) == 5


def test_same_figures_with_0_1_2_workers_and_ranking(tmp_path):
    inline = tiny(workers=0)
    assert tiny(workers=1) == inline
    assert tiny(workers=2) == inline
    assert [name for name, _ in inline.ranking] == sorted(VARIABLES, key=lambda n: -inline[n].abs_difference)
    for v in inline.variables:
        assert v.difference == pytest.approx(v.easiest.perfscore - v.hardest.perfscore)
        assert len(v.sweep) == 3 and v.fit is not None
    back = SensitivityResult.from_json(inline.to_json())
    assert back == inline
    paths = write_report(inline, tmp_path)
    assert json.loads(paths["json"].read_text())["ranking"][0]["variable"] == inline.ranking[0][0]
    assert "| 1 |" in paths["markdown"].read_text() and paths["png"].stat().st_size > 1000


def test_same_figures_on_ray(ray_cluster):
    assert tiny(executor="ray") == tiny(workers=0)


def test_interrupted_run_resumes_to_the_same_report(tmp_path):
    whole = tiny(workers=0)
    points, _ = sensitivity_points("straight", tiny_ranges(), VARIABLES, 3)
    done = []

    def stop_after_three(task):
        if len(done) == 3:
            raise KeyboardInterrupt
        done.append(task["point"])
        return run_chunk(task)

    with pytest.raises(KeyboardInterrupt):
        run_plan(points, PROTOCOL, out_dir=tmp_path, chunk_fn=stop_after_three)
    saved = (tmp_path / "chunks.jsonl").read_text().splitlines()
    assert len(saved) == 1 + 3
    assert tiny(workers=0, out_dir=tmp_path) == whole
    assert len((tmp_path / "chunks.jsonl").read_text().splitlines()) == 1 + 2 * len(points)  # 2 chunks a point


def test_bad_input_fails_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="unknown design variable.*'room_count'"):
        tiny(variables=["room_count"], out_dir=tmp_path)
    with pytest.raises(ValueError, match="unknown policy spec 'nope'"):
        run_sensitivity("nope", ranges=tiny_ranges(), variables=VARIABLES, protocol=PROTOCOL, out_dir=tmp_path)
    with pytest.raises(ValueError, match="no such file"):
        run_sensitivity(str(tmp_path / "missing.pt"), ranges=tiny_ranges(), protocol=PROTOCOL, out_dir=tmp_path)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a marl-evo checkpoint"):
        run_sensitivity(str(corrupt), ranges=tiny_ranges(), protocol=PROTOCOL, out_dir=tmp_path)
    bad_tf = tmp_path / "net"
    (tmp_path / "net.index").write_bytes(b"garbage")
    (tmp_path / "net.data-00000-of-00001").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="not a readable GA3C-CADRL checkpoint"):
        run_sensitivity(f"ga3c-cadrl:{bad_tf}", ranges=tiny_ranges(), protocol=PROTOCOL, out_dir=tmp_path)
    with pytest.raises(ValueError, match="empty"):
        run_plan([], PROTOCOL)
    with pytest.raises(ValueError, match="sweep"):
        tiny(sweep=1)
    assert not (tmp_path / "chunks.jsonl").exists()


def test_markdown_compares_with_the_paper_for_ga3c():
    result = tiny(workers=0)
    assert "paper" not in to_markdown(result)
    assert "paper (GA3C-CADRL)" in to_markdown(result, paper=True)


def test_policy_driven_pedestrians_in_a_plan(ga3c_prefix):
    spec = f"ga3c-cadrl:{ga3c_prefix}"
    points = [EvalPoint("a", tiny_ranges().moderate(), spec, spec)]
    records = run_plan(points, Protocol(episodes=2, maps=1, num_envs=2), workers=0)
    assert len(records["a"]) == 2
