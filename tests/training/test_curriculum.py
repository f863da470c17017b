"""Curriculum training: resume exactness for every shipped curriculum, a real kill, the executors, the
step budget, the logs and the train-level errors."""

from __future__ import annotations

import argparse
import io
import os
import signal
import subprocess
import sys
import time
from itertools import pairwise

import pytest
from training_helpers import (
    SHIPPED_CURRICULA,
    actor_weights,
    curriculum_file,
    curriculum_state,
    same,
    same_state,
    tiny_curriculum,
    write,
)

from marl_evo.commands.train import add_parser
from marl_evo.curriculum import read_log
from marl_evo.training import checkpoints, train
from marl_evo.training.curriculum import CurriculumTraining, record_scalars


def _log_bytes(run):
    return (run / "curriculum.jsonl").read_bytes()


@pytest.mark.parametrize("name", SHIPPED_CURRICULA)
def test_resumed_run_equals_the_uninterrupted_one(name, tmp_path):
    config = write(tmp_path / "run.toml", tiny_curriculum(curriculum_file(tmp_path, name), iterations=4))
    straight = train(config, tmp_path / "a", quiet=True, evaluate=False)
    out = io.StringIO()
    resumed = train(config, tmp_path / "b", iterations=2, quiet=True, evaluate=False)
    train(config, tmp_path / "b", stream=out, evaluate=False)
    assert "resuming at iteration 2" in out.getvalue()
    assert same(actor_weights(straight), actor_weights(resumed))
    assert same_state(curriculum_state(straight), curriculum_state(resumed))
    assert _log_bytes(straight) == _log_bytes(resumed)
    records = read_log(straight)
    # update 0, then one per iteration (SFL writes a record only when it refreshes its buffer)
    assert [r["update"] for r in records] == ([0, 2, 4] if name == "learnability" else list(range(5)))
    assert records[0]["step"] == 0
    assert all(r["step"] == 16 * r["update"] + prev["scoring_steps"] for prev, r in pairwise(records))
    assert all(r["curriculum"] == name for r in records)
    assert (straight / "curriculum.png").stat().st_size > 0


def test_schedule_and_scoring_move_in_the_tiny_runs(tmp_path):
    """The tiny sizes exercise what they are meant to: ECT raises levels and re-ranks, the population and
    SFL score configs (steps counted apart), and the slots ran the configs the curricula proposed."""
    runs = {}
    for name in ("ect", "population", "learnability"):
        config = write(tmp_path / f"train_{name}.toml", tiny_curriculum(curriculum_file(tmp_path, name), iterations=4))
        runs[name] = read_log(train(config, tmp_path / name, quiet=True, evaluate=False))
    ect = runs["ect"]
    assert any(e in ("raised", "iteration", "next") for r in ect for e in r["events"] if e) or \
        ect[-1]["level_index"] != ect[0]["level_index"]
    assert any("reranked" in r["events"] for r in ect) and ect[-1]["scoring_steps"] > 0
    for name in ("population", "learnability"):
        assert runs[name][-1]["scoring_steps"] > 0 and runs[name][-1]["scoring_episodes"] > 0
    assert all(r["train"]["episodes"] >= 0 for rs in runs.values() for r in rs)
    assert sum(r["train"]["episodes"] for r in runs["population"]) > 0


def test_killed_between_the_log_line_and_the_checkpoint(tmp_path, monkeypatch):
    """A stop after an update's record is written but before its checkpoint: the resumed log is cut back
    to the checkpoint's records and comes out as the uninterrupted one."""
    config = write(tmp_path / "run.toml", tiny_curriculum(curriculum_file(tmp_path, "population"), iterations=4,
                                                          runner={"num_steps_per_env": 8, "save_interval": 2}))
    straight = train(config, tmp_path / "a", quiet=True, evaluate=False)
    original = CurriculumTraining.after_iteration

    def dies_after_iteration_1(self, runner, it, *args):
        original(self, runner, it, *args)
        if it == 1:
            raise KeyboardInterrupt  # like a kill: the record of iteration 1 is written, model_1.pt is not

    monkeypatch.setattr(CurriculumTraining, "after_iteration", dies_after_iteration_1)
    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path / "b", quiet=True, evaluate=False)
    run = tmp_path / "b" / "run"
    assert [it for it, _ in checkpoints(run)] == [0] and len(read_log(run)) == 3
    monkeypatch.setattr(CurriculumTraining, "after_iteration", original)
    train(config, tmp_path / "b", quiet=True, evaluate=False)
    assert same(actor_weights(straight), actor_weights(run))
    assert same_state(curriculum_state(straight), curriculum_state(run))
    assert _log_bytes(straight) == _log_bytes(run)


def test_resume_after_a_real_kill(tmp_path):
    """``marl-evo train`` killed with SIGKILL mid-run, then the same command: the same weights,
    curriculum state and log as the uninterrupted run."""
    cfg = tiny_curriculum(curriculum_file(tmp_path, "population"), iterations=8)
    config = write(tmp_path / "run.toml", cfg)
    straight = train(config, tmp_path / "a", quiet=True, evaluate=False)
    command = [sys.executable, "-m", "marl_evo.cli", "train", "--config", str(config), "--out", str(tmp_path / "b"),
               "--no-eval", "--quiet"]
    run = tmp_path / "b" / "run"
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not (run / "model_2.pt").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = max(it for it, _ in checkpoints(run))
    assert done < 7
    subprocess.run(command, check=True, capture_output=True)
    assert same(actor_weights(straight), actor_weights(run))
    assert same_state(curriculum_state(straight), curriculum_state(run))
    assert _log_bytes(straight) == _log_bytes(run)


def test_scoring_on_a_pool_and_on_ray_gives_the_same_run(tmp_path, ray_cluster):
    config = write(tmp_path / "run.toml", tiny_curriculum(curriculum_file(tmp_path, "learnability"), iterations=2))
    inline = train(config, tmp_path / "inline", quiet=True, evaluate=False)
    pooled = train(config, tmp_path / "pool", quiet=True, evaluate=False, workers=2)
    on_ray = train(config, tmp_path / "ray", quiet=True, evaluate=False, executor="ray", workers=2)
    assert read_log(inline)[-1]["scoring_episodes"] > 0
    for other in (pooled, on_ray):
        assert same(actor_weights(inline), actor_weights(other))
        assert same_state(curriculum_state(inline), curriculum_state(other))
        assert _log_bytes(inline) == _log_bytes(other)


def test_step_budget_counts_scoring_steps(tmp_path):
    """total_steps ends the run at the first iteration whose training plus scoring steps reach it: a
    curriculum that scores trains fewer iterations; plain training stops at ceil(budget / batch)."""
    budget = 5 * 16
    plain_cfg = tiny_curriculum(curriculum_file(tmp_path, "uniform"), total_steps=budget)
    plain_cfg.pop("iterations")
    plain = train(write(tmp_path / "plain.toml", plain_cfg), tmp_path, quiet=True, evaluate=False)
    assert [it for it, _ in checkpoints(plain)][-1] == 4  # 5 iterations of 16 steps, no scoring
    scored_cfg = tiny_curriculum(curriculum_file(tmp_path, "learnability"), total_steps=budget)
    scored_cfg.pop("iterations")
    out = io.StringIO()
    scored = train(write(tmp_path / "scored.toml", scored_cfg), tmp_path, stream=out, evaluate=False)
    last = [it for it, _ in checkpoints(scored)][-1]
    records = read_log(scored)
    assert last < 4 and (last + 1) * 16 + records[-1]["scoring_steps"] >= budget
    assert f"+ scoring {records[-1]['scoring_steps']:,} of {budget:,}" in out.getvalue()
    # the same command again: the budget is spent, nothing more to train
    out = io.StringIO()
    train(write(tmp_path / "scored.toml", scored_cfg), tmp_path, stream=out, evaluate=False)
    assert "nothing to train" in out.getvalue()


def test_tensorboard_scalars_of_a_record():
    record = {"step": 640, "scoring_steps": 40, "scoring_episodes": 4, "gate": 0.75,
              "train": {"episodes": 3, "steps": 30, "perfscore": 0.5, "success": 1 / 3},
              "levels": {"room_number": 0.25, "pedestrian_speed": 1.0},
              "spread": {"room_number": [0.0, 0.1, 0.2, 0.4, 1.0]},
              "window": {"mean": 0.6, "lower": 0.55}, "fitness": {"mean": 0.1, "max": None}}
    got = record_scalars(record)
    assert got == pytest.approx({
        "Curriculum/level/room_number": 0.25, "Curriculum/level/pedestrian_speed": 1.0,
        "Curriculum/spread/room_number": 0.3, "Curriculum/median/room_number": 0.2,
        "Curriculum/train_perfscore": 0.5, "Curriculum/train_success": 1 / 3, "Curriculum/gate": 0.75,
        "Curriculum/window_mean": 0.6, "Curriculum/window_lower": 0.55, "Curriculum/fitness_mean": 0.1,
        "Curriculum/total_steps": 640, "Curriculum/scoring_steps": 40, "Curriculum/scoring_episodes": 4,
    })


def test_tensorboard_gets_the_curriculum_scalars(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    config = write(tmp_path / "run.toml", tiny_curriculum(curriculum_file(tmp_path, "population"), iterations=2))
    run = train(config, tmp_path, quiet=True, evaluate=False)
    events = EventAccumulator(str(run))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"Curriculum/level/room_number", "Curriculum/spread/pedestrian_number", "Curriculum/train_perfscore",
            "Curriculum/gate", "Curriculum/scoring_steps"} <= tags
    assert [e.step for e in events.Scalars("Curriculum/scoring_steps")] == [0, 1, 2]


def test_bad_curriculum_input_fails_before_training(tmp_path):
    missing = tiny_curriculum(tmp_path / "no_such_curriculum.toml")
    with pytest.raises(ValueError, match=r"curriculum = '.*no_such_curriculum.toml': file not found"):
        train(write(tmp_path / "run.toml", missing), tmp_path / "out", quiet=True)
    not_one = write(tmp_path / "not_a_curriculum.toml", {"seed": 1, "num_envs": 2})  # a training-like TOML
    config = write(tmp_path / "plain.toml", tiny_curriculum(curriculum_file(tmp_path, "uniform")))
    with pytest.raises(ValueError, match=r"--curriculum = '.*not_a_curriculum.toml'.*missing key 'name'"):
        train(config, tmp_path / "out", quiet=True, curriculum=not_one)
    unknown = write(tmp_path / "unknown.toml", {"name": "curious"})
    with pytest.raises(ValueError, match=r"unknown curriculum; expected one of"):
        train(config, tmp_path / "out", quiet=True, curriculum=unknown)
    with pytest.raises(ValueError, match=r"learn_pedestrians = true cannot be used with a curriculum"):
        train(tiny_curriculum(curriculum_file(tmp_path, "uniform"), learn_pedestrians=True), tmp_path / "out",
              name="x", quiet=True)
    with pytest.raises(ValueError, match=r"total_steps = 0: expected an integer >= 1"):
        train(tiny_curriculum(curriculum_file(tmp_path, "uniform"), total_steps=0), tmp_path / "out", name="x")
    assert not (tmp_path / "out").exists()  # nothing started


def test_train_command_with_curriculum_override(tmp_path, capsys):
    from training_helpers import tiny

    config = write(tmp_path / "plain.toml", tiny(iterations=1, env=tiny_curriculum("x")["env"]))
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "--config", str(config), "--out", str(tmp_path / "runs"), "--no-eval",
                              "--curriculum", str(curriculum_file(tmp_path, "fixed_hardest"))])
    assert args.func(args) == 0
    assert "+ scoring 0" in capsys.readouterr().out
    run = tmp_path / "runs" / "plain"
    assert {"curriculum.jsonl", "curriculum.png"} <= {p.name for p in run.iterdir()}
    assert read_log(run)[-1]["curriculum"] == "fixed_hardest"


def test_bench_rows_per_curriculum(tmp_path):
    """The learning bench's curriculum rows at tiny sizes (one curriculum of one config, compared with
    plain training on that config too, and one that scores): a rate, an own-cost share and a scoring
    count per curriculum beside the plain rows (figures are not judged here)."""
    from marl_evo.bench.learning import curriculum_rows

    env = tiny_curriculum("x")["env"]
    names = ("fixed_hardest", "learnability")
    files = {n: str(curriculum_file(tmp_path, n)) for n in names}
    rows = curriculum_rows(curricula=files, env=env, num_envs=2, steps=8, iterations=1)
    assert len(rows) == 2 + 3 * len(names)
    assert rows[0][2] == "samples/s" and rows[0][1] > 0
    assert any("no curriculum, fixed_hardest's one config" in r[0] for r in rows)
    for name in names:
        mine = [r for r in rows if f"curriculum {name}" in r[0]]
        assert [u for _, _, u in mine] == ["samples/s", "% of time", "steps"]
        assert mine[0][1] > 0 and 0 <= mine[1][1] < 100
        assert (mine[2][1] > 0) == (name == "learnability")  # SFL scores its candidates at the first update
    assert "of plain on the same config" in next(r[0] for r in rows if "curriculum fixed_hardest, paper" in r[0])
