"""``train``: a training config -> a run folder (resolved config, logs, checkpoints, policy, evaluation);
rerunning it resumes from the newest checkpoint."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w
import torch

from marl_evo.config import EnvConfig, load_toml
from marl_evo.threads import limit_threads
from marl_evo.training.checkpoint import export_policy, policy_meta, resume, runner_class
from marl_evo.training.config import (
    check_int,
    config_differences,
    load_training_config,
    resolve_training_config,
    stored_form,
    train_cfg,
)
from marl_evo.training.evaluation import final_evaluation
from marl_evo.training.progress import Progress

__all__ = ["build_env", "train"]


def build_env(config: Mapping[str, Any]):
    """The training environment of a resolved config."""
    from marl_evo.vec_env import CrowdVecEnv

    return CrowdVecEnv(
        EnvConfig.from_dict(config["env"]),
        config["num_envs"],
        seed=config["seed"],
        observation=config["observation"],
        actions=config["actions"],
        learn_pedestrians=config["learn_pedestrians"],
        map_pool=config["map_pool"] or None,
        prefetch=config.get("prefetch", False),
    )


def train(
    config: str | Path | Mapping[str, Any],
    out: str | Path = "runs",
    *,
    iterations: int | None = None,
    name: str | None = None,
    quiet: bool = False,
    evaluate: bool = True,
    stream: Any = None,
) -> Path:
    """Train (or resume) the run of ``config`` in ``out/NAME``; returns the run folder.

    ``config``: a training TOML path or an already resolved dict (then give ``name``). ``iterations``
    overrides the config's total. With ``evaluate``, the finished run is evaluated into evaluation.json.
    """
    if isinstance(config, (str, Path)):
        name = name or Path(config).stem
        resolved = load_training_config(config)
    else:
        if name is None:
            raise ValueError("train(config=dict) needs a run name")
        resolved = resolve_training_config(config)
    if iterations is not None:
        resolved["iterations"] = check_int("command line", "--iterations", iterations, 1)
    resolved = stored_form(resolved)  # exactly what config.toml holds
    stream = stream or sys.stdout
    run_dir = Path(out) / name
    stored_path = run_dir / "config.toml"
    if stored_path.exists():
        stored = load_toml(stored_path)
        diff = config_differences(stored, resolved)
        if diff:
            raise ValueError(
                f"run folder {str(run_dir)!r} holds a run with a different config (differs in {diff[:8]}); "
                "use another --out, or remove the folder to start over"
            )
    run_dir.mkdir(parents=True, exist_ok=True)
    stored_path.write_text(tomli_w.dumps(resolved))

    limit_threads(resolved["threads"])
    torch.manual_seed(resolved["seed"])
    env = build_env(resolved)
    Runner = runner_class()
    log_file = open(run_dir / "train.log", "a", encoding="utf-8")
    try:
        with contextlib.redirect_stdout(log_file):
            runner = Runner(env, train_cfg(resolved), log_dir=str(run_dir), device="cpu")
            runner.add_git_repo_to_log(str(Path(__file__).resolve()))
        runner.policy = policy_meta(resolved, env)
        done = resume(runner, run_dir, stream)
        remaining = resolved["iterations"] - done
        if remaining > 0:
            progress = Progress(runner, log_file, stream, resolved["iterations"], quiet)
            if not quiet:
                what = f"resuming at iteration {done}" if done else "starting"
                print(f"train {name}: {what}, {remaining} iteration(s) of {runner.cfg['num_steps_per_env']} steps x "
                      f"{env.num_envs} agents -> {run_dir}", file=stream, flush=True)
            progress.t0 = time.perf_counter()
            with contextlib.redirect_stdout(log_file):
                runner.learn(remaining)
        elif not quiet:
            print(f"train {name}: already at {done} iteration(s), nothing to train", file=stream, flush=True)
    finally:
        log_file.close()
        env.close()
    export_policy(run_dir)
    if evaluate:
        final_evaluation(run_dir, resolved, stream, quiet)
    return run_dir
