"""Experiment suites keep every finished (cell, policy) in a store: resumed runs and added policies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from marl_evo.cli import main
from marl_evo.evaluation import suites
from marl_evo.evaluation.suites import load_suite, run_suite, suite_fingerprint
from marl_evo.executors import ChunkStore

TINY = (Path(__file__).parents[1] / "data" / "tiny_suite.toml").read_text()
TWO_CELLS = TINY + """
[[cells]]
name = "Three walkers"
config = { pedestrian_number = 3 }
paper = [0.4]
"""


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TWO_CELLS)
    return load_suite(path)


def _counting(monkeypatch):
    calls = []
    real = suites._run

    def run(policy, *args, **kwargs):
        calls.append(policy.spec if hasattr(policy, "spec") else policy)
        return real(policy, *args, **kwargs)

    monkeypatch.setattr(suites, "_run", run)
    return calls


def _same(a, b):
    assert [r["cell"] for r in a["rows"]] == [r["cell"] for r in b["rows"]]
    for ra, rb in zip(a["rows"], b["rows"]):
        for spec in ra["policies"]:
            pa, pb = ra["policies"][spec], rb["policies"][spec]
            assert pa["summary"] == pb["summary"] and pa["runs"] == pb["runs"]
            np.testing.assert_array_equal(pa["example"]["robot"], pb["example"]["robot"])
            np.testing.assert_array_equal(pa["example"]["walls"], pb["example"]["walls"])
            assert len(pa["example"]["others"]) == len(pb["example"]["others"])


def test_added_policy_runs_alone_and_the_rest_is_read_back(tiny, tmp_path, monkeypatch):
    store = ChunkStore(tmp_path / "runs.jsonl", suite_fingerprint(tiny, num_envs=2))
    first = run_suite(tiny, ["straight"], num_envs=2, store=store)
    calls = _counting(monkeypatch)
    both = run_suite(tiny, ["straight", "wp+straight"], num_envs=2, store=store)
    assert len(calls) == 2  # wp+straight in each of the two cells; straight read back
    fresh = run_suite(tiny, ["straight", "wp+straight"], num_envs=2)
    _same(both, fresh)
    _same(first, fresh)
    assert all(r["policies"]["straight"]["wall_time_s"] >= 0.0 for r in both["rows"])


def test_a_store_of_other_settings_is_refused(tiny, tmp_path):
    path = tmp_path / "runs.jsonl"
    run_suite(tiny, ["straight"], num_envs=2, store=ChunkStore(path, suite_fingerprint(tiny, num_envs=2)))
    with pytest.raises(ValueError, match="other settings"):
        run_suite(tiny, ["straight"], num_envs=3, store=ChunkStore(path, suite_fingerprint(tiny, num_envs=3)))
    assert suite_fingerprint(tiny, quick=True) != suite_fingerprint(tiny)


def test_a_changed_checkpoint_is_run_again(tmp_path):
    ckpt = tmp_path / "p.pt"
    ckpt.write_bytes(b"one")
    before = suites._spec_digest(f"wp+{ckpt}")
    assert before == suites._spec_digest(str(ckpt)) != ""
    ckpt.write_bytes(b"two")
    assert suites._spec_digest(str(ckpt)) != before
    assert suites._spec_digest("straight") == ""
    prefix = tmp_path / "network_1"
    (tmp_path / "network_1.index").write_bytes(b"i")
    assert suites._spec_digest(f"ga3c-cadrl:{prefix}") != ""


def test_experiment_command_resumes_from_its_out_folder(tiny, tmp_path, capsys, monkeypatch):
    out = tmp_path / "exp"
    args = ["experiment", str(tmp_path / "tiny.toml"), "--policies", "straight", "--out", str(out), "--num-envs", "2"]
    assert main(args) == 0
    table = (out / "tiny.md").read_text()
    assert "Wall time per policy [s]: straight " in table
    capsys.readouterr()
    calls = _counting(monkeypatch)
    assert main(args) == 0
    assert calls == [] and "(saved earlier)" in capsys.readouterr().out
    assert (out / "tiny.md").read_text().split("Wall time")[0] == table.split("Wall time")[0]


def test_fresh_runs_everything_again_but_not_for_a_bad_spec(tiny, tmp_path, capsys, monkeypatch):
    out = tmp_path / "exp"
    args = ["experiment", str(tmp_path / "tiny.toml"), "--policies", "straight", "--out", str(out), "--num-envs", "2"]
    assert main(args) == 0
    store = out / "tiny-runs.jsonl"
    kept = store.read_text()
    assert main(["experiment", str(tmp_path / "tiny.toml"), "--policies", "no_such_policy", "--out", str(out),
                 "--fresh"]) != 0
    assert store.read_text() == kept  # a mistyped spec forgets nothing
    calls = _counting(monkeypatch)
    assert main([*args, "--fresh"]) == 0
    assert len(calls) == 2 and "(saved earlier)" not in capsys.readouterr().out
    assert store.read_text().count("\n") == kept.count("\n")  # the same results, written again
