"""Imitation before PPO: the [teacher] table, the action codec, a taught student, exact resume."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import torch
from training_helpers import actor_weights, same, tiny, write

from marl_evo.controllers.action_codes import decode_continuous
from marl_evo.policies import load
from marl_evo.policies.registry import TorchPolicy
from marl_evo.training import resolve_training_config, train
from marl_evo.training.imitation import imitation_steps, normalised_actions, start_steps

TEACHER = {"policy": "straight", "bc_steps": 48, "dagger_rounds": 1, "dagger_steps": 16, "epochs": 30,
           "batch_size": 16, "learning_rate": 3e-3}


@pytest.mark.parametrize(
    "change, pattern",
    [
        ({"teachr": 1}, r"unknown key\(s\) \['teachr'\]"),
        ({"bc_steps": -1}, r"teacher.bc_steps = -1: expected an integer >= 0"),
        ({"beta": 1.5}, r"teacher.beta = 1.5: expected a number in \[0, 1\]"),
        ({"std": 0}, r"teacher.std = 0"),
        ({"bc_steps": 0, "dagger_rounds": 0}, r"imitates nothing"),
        ({"policy": "nope"}, r"teacher.policy: .*unknown policy spec 'nope'"),
        ({"policy": "policies/ppo_open_arena.pt"}, r"acts from observations; a teacher must act from the world state"),
    ],
)
def test_teacher_table_errors_name_the_field(change, pattern, tmp_path, monkeypatch):
    monkeypatch.chdir(__import__("pathlib").Path(__file__).resolve().parents[2])
    with pytest.raises(ValueError, match=pattern):
        resolve_training_config(tiny(teacher={**TEACHER, **change}), tmp_path, "tiny.toml")
    with pytest.raises(ValueError, match=r"\[teacher\] needs actions = 'continuous'"):
        resolve_training_config(tiny(teacher=TEACHER, actions="discrete"), tmp_path, "tiny.toml")


def test_normalised_actions_invert_the_decoder():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.uniform(0.2, 2.0, 50)
        turn = rng.uniform(0.1, 1.5, 50)
        raw = rng.uniform(-1, 1, (50, 2))
        back = normalised_actions(decode_continuous(raw, v, turn), "continuous", v, turn)
        np.testing.assert_allclose(back, raw, atol=1e-12)
    # out of range (faster than the top speed, a sharper turn) clips to the box
    assert normalised_actions(np.array([[3.0, -9.0]]), "continuous", np.array([1.0]), np.array([1.0])).tolist() == [[1.0, -1.0]]


def test_student_learns_the_teacher_and_the_run_resumes_exactly(tmp_path):
    cfg = tiny(iterations=2, teacher=TEACHER)
    config = write(tmp_path / "tiny.toml", cfg)
    out = io.StringIO()
    run = train(config, tmp_path / "a", stream=out, evaluate=False)
    text = out.getvalue()
    assert "imitation, behaviour cloning: teacher share 1.00" in text and "DAgger round 1: teacher share 0.50" in text
    assert "imitation 64" in text  # the phase's steps count beside PPO's
    log = [json.loads(line) for line in (run / "imitation" / "imitation.jsonl").read_text().splitlines()]
    assert [r["round"] for r in log] == [0, 1] and [r["samples"] for r in log] == [48, 64]
    data = np.load(run / "imitation" / "round_0.npz")
    labels = data["labels"]
    # the student fits the teacher far better than the labels' own spread (its loss is the mean squared error)
    assert log[-1]["loss"] < 0.25 * float(labels.var(axis=0).sum() + (labels.mean(axis=0) ** 2).sum())
    assert imitation_steps(resolve_training_config(cfg, tmp_path)) == 64
    student = load(str(run / "imitation" / "student.pt"))
    assert isinstance(student, TorchPolicy)
    # the std PPO starts from is the table's
    std = torch.exp(torch.load(run / "imitation" / "student_1.pt", weights_only=True)["distribution.log_std_param"])
    assert not torch.allclose(std, torch.full_like(std, 0.2))  # the saved round keeps what the fit left
    first = torch.load(run / "model_0.pt", weights_only=True)["actor_state_dict"]
    assert torch.allclose(torch.exp(first["distribution.log_std_param"]), torch.tensor(0.2), atol=0.05)

    # the learning curves: PPO's iterations after the imitation's 64 steps, and the two rounds
    from marl_evo.training.curves import plot_learning_curves, training_curves

    curves = training_curves(run)
    assert curves["steps"] == [64 + 16, 64 + 32] and [r["at"] for r in curves["imitation"]] == [48, 64]
    png = plot_learning_curves(run, tmp_path / "curves.png",
                               [{"steps": 64, "success": 0.5, "low": 0.2, "high": 0.8, "label": "student"}])
    assert png.stat().st_size > 10_000

    # stopped after the behaviour-cloning round: the same command goes on to the same weights
    resumed = tmp_path / "b" / "tiny"
    train(config, tmp_path / "b", quiet=True, evaluate=False)
    for name in ("round_1.npz", "student_1.pt", "student.pt"):
        (resumed / "imitation" / name).unlink()
    for p in resumed.glob("model_*.pt"):
        p.unlink()
    out = io.StringIO()
    train(config, tmp_path / "b", stream=out, evaluate=False)
    assert "behaviour cloning" not in out.getvalue() and "DAgger round 1" in out.getvalue()
    assert same(actor_weights(run), actor_weights(resumed))
    a = torch.load(run / "imitation" / "student_1.pt", weights_only=True)
    b = torch.load(resumed / "imitation" / "student_1.pt", weights_only=True)
    assert same(a, b)


def test_init_starts_ppo_from_a_student_and_counts_its_steps(tmp_path):
    taught = train(write(tmp_path / "tiny.toml", tiny(iterations=1, teacher=TEACHER)), tmp_path / "a", quiet=True,
                   evaluate=False)
    student = taught / "imitation" / "student.pt"
    assert torch.load(student, weights_only=True)["policy"]["environment_steps"] == 64
    cfg = tiny(iterations=3, total_steps=64 + 16, init=str(student))
    assert start_steps(resolve_training_config(cfg, tmp_path)) == 64
    out = io.StringIO()
    run = train(write(tmp_path / "init.toml", cfg), tmp_path / "b", stream=out, evaluate=False)
    assert "start 64" in out.getvalue()
    # the budget holds the student's 64 steps: one PPO iteration of 16, not three
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt"]
    # PPO started from the student's weights: one small update away from them, far from a fresh actor's
    start = torch.load(student, weights_only=True)["actor_state_dict"]
    after = actor_weights(run)
    fresh = actor_weights(train(write(tmp_path / "fresh.toml", tiny(iterations=1)), tmp_path / "c", quiet=True,
                                evaluate=False))
    gap = lambda a, b: sum(float((a[k] - b[k]).abs().sum()) for k in a if "std" not in k)  # noqa: E731
    assert gap(after, start) < 0.1 * gap(fresh, start)
    with pytest.raises(ValueError, match=r"init and \[teacher\] both set"):
        resolve_training_config(tiny(init=str(student), teacher=TEACHER), tmp_path)
    with pytest.raises(ValueError, match=r"init = 'nope.pt': no file at"):
        resolve_training_config(tiny(init="nope.pt"), tmp_path)
    wider = tiny(iterations=1, init=str(student), actor={"hidden_dims": [32], "lidar_bins": 12})
    with pytest.raises(ValueError, match=r"its actor does not fit this config's \[actor\]"):
        train(write(tmp_path / "wider.toml", wider), tmp_path / "d", quiet=True, evaluate=False)


def test_a_student_of_full_memory_observations_trains_and_is_evaluated_by_path(tmp_path):
    """The observation kind flows from the training TOML to the models, the policy file and evaluation."""
    from marl_evo.config import EnvConfig
    from marl_evo.evaluation.rollout import evaluate

    cfg = tiny(iterations=1, observation="full+memory", teacher=dict(TEACHER, dagger_rounds=0))
    run = train(write(tmp_path / "tiny.toml", cfg), tmp_path / "runs", quiet=True, evaluate=False)
    policy = load(str(run / "policy.pt"))
    assert policy.observation == "full+memory" and policy.meta["obs_dim"] == 36 + 5 + 15 * 3
    config = EnvConfig(**{k: v for k, v in cfg["env"].items() if k != "reward"})
    for spec in (str(run / "policy.pt"), "wp+" + str(run / "policy.pt")):
        report = evaluate(config, spec, episodes=2, seed=0, num_envs=2)
        assert len(report["episodes"]) == 2
