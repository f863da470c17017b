"""Training runs: config validation, run folders, seeding, resumption, GA3C-CADRL fine-tuning, the command."""

from __future__ import annotations

import argparse
import io
import json

import pytest
import torch
from training_helpers import TINY_ENV, actor_weights, same, tiny, write

from marl_evo.commands.train import add_parser
from marl_evo.config import EnvConfig
from marl_evo.policies import load
from marl_evo.policies.ga3c_cadrl import GA3CCADRL
from marl_evo.policies.registry import TorchPolicy
from marl_evo.training import checkpoints, resolve_training_config, train


@pytest.mark.parametrize(
    "change, pattern",
    [
        ({"epochs": 3}, r"\[top level\] has unknown key\(s\) \['epochs'\]; allowed keys"),
        ({"runner": {"steps": 8}}, r"\[runner\] has unknown key\(s\) \['steps'\].*num_steps_per_env"),
        ({"algorithm": {"lr": 0.1}}, r"\[algorithm\] has unknown key\(s\) \['lr'\].*learning_rate"),
        ({"actor": {"hidden": [8]}}, r"\[actor\] has unknown key\(s\) \['hidden'\].*hidden_dims"),
        ({"actor": {"distribution_cfg": {"class_name": "GaussianDistribution", "sigma": 1}}},
         r"\[actor.distribution_cfg\] has unknown key\(s\) \['sigma'\]"),
        ({"critic": {"class_name": "no.such:Model"}}, r"\[critic\] class_name = 'no.such:Model' could not be resolved"),
        ({"evaluation": {"runs": 3}}, r"\[evaluation\] has unknown key\(s\) \['runs'\]"),
        ({"observation": "camera"}, r"observation = 'camera'"),
        ({"num_envs": 0}, r"num_envs = 0: expected an integer >= 1"),
        ({"env": {"pedestrain_number": 3}}, r"\[env\]: EnvConfig: unknown key\(s\) \['pedestrain_number'\]"),
        ({"env": "no_such_file.toml"}, r"config file not found"),
        ({"evaluation": {"pedestrian_policy": "nope"}}, r"unknown policy spec 'nope'"),
    ],
)
def test_config_errors_name_the_key(change, pattern, tmp_path):
    cfg = tiny()
    for key, value in change.items():
        cfg[key] = {**cfg[key], **value} if isinstance(cfg.get(key), dict) and isinstance(value, dict) else value
    with pytest.raises(ValueError, match=pattern):
        resolve_training_config(cfg, tmp_path, "tiny.toml")
    with pytest.raises(ValueError, match="missing \\[env\\]"):
        resolve_training_config({k: v for k, v in tiny().items() if k != "env"}, tmp_path)


def test_env_file_with_overrides(tmp_path):
    EnvConfig(**{k: v for k, v in TINY_ENV.items() if k != "reward"}).to_toml(tmp_path / "scenario.toml")
    cfg = tiny(env={"file": "scenario.toml", "pedestrian_number": 1, "reward": {"goal": 2.0}})
    resolved = resolve_training_config(cfg, tmp_path)
    assert resolved["env"]["pedestrian_number"] == 1 and resolved["env"]["reward"]["goal"] == 2.0
    assert resolved["env"]["arena_size"] == 8.0
    assert resolved["actor"]["lidar_beams"] == 36  # the model follows the env's lidar


def test_run_folder_seeds_and_resume(tmp_path):
    config = write(tmp_path / "tiny.toml", tiny(iterations=2))
    out = io.StringIO()
    run = train(config, tmp_path / "a", stream=out)
    assert run == tmp_path / "a" / "tiny"
    names = {p.name for p in run.iterdir()}
    assert {"config.toml", "train.log", "policy.pt", "evaluation.json", "model_0.pt", "model_1.pt"} <= names
    assert any(n.startswith("events.out.tfevents") for n in names)
    assert "it 2/2" in out.getvalue()
    report = json.loads((run / "evaluation.json").read_text())
    assert report["summary"]["episodes"] == 2 and report["seeds"] == [0, 1]
    assert isinstance(load(str(run)), TorchPolicy)

    # the same command with more iterations continues from the last checkpoint...
    out = io.StringIO()
    train(config, tmp_path / "a", iterations=4, stream=out, evaluate=False)
    assert "resuming at iteration 2" in out.getvalue()
    assert [it for it, _ in checkpoints(run)] == [0, 1, 2, 3]
    # ... exactly as an uninterrupted run of 4 iterations
    straight = train(config, tmp_path / "b", iterations=4, quiet=True, evaluate=False)
    assert same(actor_weights(run), actor_weights(straight))
    # a finished run does not train again; a changed config is refused
    out = io.StringIO()
    train(config, tmp_path / "a", iterations=4, stream=out, evaluate=False)
    assert "nothing to train" in out.getvalue()
    changed = write(tmp_path / "tiny.toml", tiny(iterations=2, seed=9))
    with pytest.raises(ValueError, match="different config.*seed"):
        train(changed, tmp_path / "a", quiet=True)


def test_resume_after_a_kill_mid_run(tmp_path):
    config = write(tmp_path / "tiny.toml", tiny(iterations=3))
    run = train(config, tmp_path / "a", quiet=True, evaluate=False)
    # a kill during iteration 2: its checkpoint is missing, a half-written one is left behind
    (run / "model_2.pt").unlink()
    (run / "model_1.pt").write_bytes((run / "model_1.pt").read_bytes()[:100])
    out = io.StringIO()
    train(config, tmp_path / "a", stream=out, evaluate=False)
    assert "skipping unreadable checkpoint model_1.pt" in out.getvalue()
    assert "resuming at iteration 1" in out.getvalue()
    reference = train(config, tmp_path / "b", quiet=True, evaluate=False)
    assert same(actor_weights(run), actor_weights(reference))


def test_same_seed_same_weights_different_seed_different(tmp_path):
    a = train(tiny(), tmp_path / "a", name="x", quiet=True, evaluate=False)
    b = train(tiny(), tmp_path / "b", name="x", quiet=True, evaluate=False)
    c = train(tiny(seed=2), tmp_path / "c", name="x", quiet=True, evaluate=False)
    assert same(actor_weights(a), actor_weights(b))
    assert not same(actor_weights(a), actor_weights(c))


def test_ppo_fine_tunes_the_published_ga3c_cadrl(tmp_path, ga3c_prefix):
    cfg = tiny(observation="ga3c", actions="discrete", learn_pedestrians=True, iterations=2)
    cfg["actor"] = {"checkpoint": ga3c_prefix}
    cfg["critic"] = {"checkpoint": ga3c_prefix}
    cfg["algorithm"] = {"num_learning_epochs": 1, "num_mini_batches": 2, "learning_rate": 1e-3}
    run = train(cfg, tmp_path, name="ga3c", quiet=True)
    published = {f"mlp.net.{k}": v for k, v in GA3CCADRL.from_tf_checkpoint(ga3c_prefix).state_dict().items()}
    tuned = actor_weights(run)
    assert published.keys() == tuned.keys()
    assert any(not torch.equal(published[k], tuned[k]) for k in published)  # PPO changed the weights
    assert max((published[k] - tuned[k]).abs().max().item() for k in published) < 0.1  # ... a little
    policy = load(str(run))
    assert policy.observation == "ga3c" and policy.actions == "discrete"
    assert json.loads((run / "evaluation.json").read_text())["summary"]["episodes"] == 2


def test_train_command(tmp_path, capsys):
    config = write(tmp_path / "tiny.toml", tiny(iterations=1))
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "--config", str(config), "--out", str(tmp_path / "runs"), "--no-eval"])
    assert args.func(args) == 0
    assert "it 1/1" in capsys.readouterr().out
    assert (tmp_path / "runs" / "tiny" / "policy.pt").exists()
    assert not (tmp_path / "runs" / "tiny" / "evaluation.json").exists()


def test_train_command_takes_threads_and_a_resumed_run_may_change_them(tmp_path, capsys):
    """`--threads N` as the README and the policies' comments show it; the stored config keeps the last."""
    from marl_evo.config import load_toml

    config = write(tmp_path / "tiny.toml", tiny(iterations=1))
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers(dest="command"))
    for threads, iterations in (("1", "1"), ("2", "2")):
        args = parser.parse_args(["train", "--config", str(config), "--out", str(tmp_path / "runs"), "--no-eval",
                                  "--threads", threads, "--iterations", iterations])
        assert args.func(args) == 0
        assert load_toml(tmp_path / "runs" / "tiny" / "config.toml")["threads"] == int(threads)
    assert "resuming at iteration 1" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--threads = 0: expected an integer >= 1"):
        train(config, tmp_path / "runs", threads=0, quiet=True)
