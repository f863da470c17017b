"""policies/evolutionary_ga3c.toml: the published GA3C-CADRL fine-tuned by PPO under the paper's ECT.

The shipped config is checked as it is, its sizes aside: it points at the standard checkpoint location,
its first update acts exactly as the published network, a tiny run of it advances the ECT schedule on
the real gate, and what it exports loads by path and inside the navigator.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from training_helpers import REPO, write

from marl_evo.config import load_toml
from marl_evo.curriculum import read_log
from marl_evo.policies import load
from marl_evo.policies.ga3c_cadrl import GA3CCADRL
from marl_evo.policies.registry import NavigatorPolicy, TorchPolicy
from marl_evo.training import (
    load_training_config,
    policy_meta,
    resolve_training_config,
    runner_class,
    train,
    train_cfg,
)
from marl_evo.training.curriculum import CurriculumTraining
from marl_evo.training.run import build_env

CONFIG = REPO / "policies" / "evolutionary_ga3c.toml"


def _config(tmp_path: Path, prefix: str, *, num_envs: int, window: int | None = None) -> dict:
    """The shipped config (absolute paths) with ``num_envs`` environments and the checkpoint at ``prefix``;
    with ``window``, a copy of curricula/ect.toml whose rolling window is that short (gate unchanged)."""
    data = load_toml(CONFIG)
    data["curriculum"] = str(REPO / "curricula" / "ect.toml")
    if window is not None:
        import tomli_w

        ect = load_toml(REPO / "curricula" / "ect.toml")
        for key in ("ranges", "ranking"):
            ect[key] = str((REPO / "curricula" / ect[key]).resolve())
        ect["window"] = window
        data["curriculum"] = str(tmp_path / "ect.toml")
        (tmp_path / "ect.toml").write_text(tomli_w.dumps(ect))
    data["num_envs"] = num_envs
    data["map_pool"] = num_envs
    data["runner"] = {**data["runner"], "save_interval": 1}
    data["evaluation"] = {"episodes": 2, "seed": 0, "num_envs": 2}
    for name in ("actor", "critic"):
        data[name] = {**data[name], "checkpoint": prefix}
    return data


def test_shipped_config_reads_the_checkpoint_from_the_shared_folder():
    resolved = load_training_config(CONFIG)
    expected = str((REPO.parent / "shared" / "ga3c_cadrl" / "network_01900000").resolve())
    assert resolved["actor"]["checkpoint"] == resolved["critic"]["checkpoint"] == expected
    assert resolved["observation"] == "ga3c" and resolved["actions"] == "discrete"
    assert resolved["curriculum"] == str(REPO / "curricula" / "ect.toml")
    assert resolved["env"]["end_on_collision"] is False and resolved["env"]["reward"]["progress_weight"] == 0.2
    ect = load_training_config(REPO / "policies" / "curriculum_ect.toml")
    assert resolved["env"] == ect["env"]  # the from-scratch ECT run's training env
    assert resolved["algorithm"]["schedule"] == "fixed"  # adaptive would raise the rate on small KLs
    assert resolved["algorithm"]["learning_rate"] < ect["algorithm"]["learning_rate"]
    assert resolved["algorithm"]["entropy_coef"] < ect["algorithm"]["entropy_coef"]


def test_iteration_zero_acts_as_the_published_network(tmp_path, ga3c_prefix):
    """The runner the training builds, before any update: on observations of the curriculum's first
    episodes its actor's distribution and greedy actions are the published network's, and so is the
    critic's value."""
    resolved = resolve_training_config(_config(tmp_path, ga3c_prefix, num_envs=8), REPO / "policies")
    course = CurriculumTraining(resolved, tmp_path)
    env = build_env(resolved, course.curriculum)
    try:
        runner = runner_class()(env, train_cfg(resolved), log_dir=None, device="cpu")
        runner.policy = policy_meta(resolved, env)
        course.start(runner, env, 0)
        obs = env.get_observations()
        x = obs["policy"]
        assert x.shape == (8, 138) and (x[:, 0] > 0).all()  # the robots see pedestrians
        logits, value = GA3CCADRL.from_tf_checkpoint(ga3c_prefix)(x)
        actor, critic = runner.alg.actor, runner.alg.critic
        with torch.no_grad():
            assert torch.equal(actor(obs)[:, 0].long(), logits.argmax(-1))
            actor(obs, stochastic_output=True)
            torch.testing.assert_close(actor.distribution.probs, torch.softmax(logits, -1))
            torch.testing.assert_close(critic(obs)[:, 0], value)
    finally:
        env.close()


def test_tiny_fine_tune_advances_ect_and_exports_a_loadable_policy(tmp_path, ga3c_prefix):
    """Three iterations of 4 environments with ECT's window cut to 4 episodes: the published network
    passes the real 0.75 gate in the open arena, so the schedule raises room number; the run folder
    loads as a policy by path and inside the navigator."""
    config = write(tmp_path / "evolutionary_ga3c.toml", _config(tmp_path, ga3c_prefix, num_envs=4, window=4))
    run = train(config, tmp_path / "runs", iterations=3, quiet=True)
    records = read_log(run)
    assert [r["update"] for r in records] == [0, 1, 2, 3]
    assert [r["step"] for r in records] == [0, 128, 256, 384]
    assert records[0]["level_index"]["room_number"] == 0 and records[0]["values"]["room_number"] == 0
    assert "raise" in [e for r in records for e in r["events"]]
    assert records[-1]["level_index"]["room_number"] > 0 and records[-1]["values"]["room_number"] > 0
    assert all(r["gate"] == 0.75 for r in records)

    policy = load(str(run))
    assert isinstance(policy, TorchPolicy) and policy.observation == "ga3c" and policy.actions == "discrete"
    x = np.load(Path(ga3c_prefix).parent / "reference_outputs.npz")["x"][:16].astype(np.float32)
    assert policy(x).shape == (16, 2)
    navigator = load(f"wp+{run}")
    assert isinstance(navigator, NavigatorPolicy) and isinstance(navigator.inner, TorchPolicy)
    assert (run / "evaluation.json").exists() and (run / "curriculum.png").stat().st_size > 0
    # the exported file names its start weights, not this machine's path to them
    meta = torch.load(run / "policy.pt", weights_only=True)["policy"]
    assert meta["actor"]["checkpoint"] == Path(ga3c_prefix).name


def test_a_missing_start_checkpoint_is_refused_before_the_run_folder_is_written(tmp_path):
    from marl_evo.training import train

    missing = str(tmp_path / "nowhere" / "network_01900000")
    with pytest.raises(ValueError, match=r"\[actor\] checkpoint = .*nowhere/network_01900000.*\.index not found"):
        train(_config(tmp_path, missing, num_envs=2), tmp_path / "runs", name="eg3c", quiet=True)
    assert not (tmp_path / "runs").exists()
