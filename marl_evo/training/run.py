"""``train``: a training config -> a run folder (resolved config, logs, checkpoints, policy, evaluation);
rerunning it resumes from the newest checkpoint.

A step budget (``total_steps``) ends the run after the first iteration at which the run's
environment steps (training steps plus a curriculum's scoring steps and the imitation phase's steps,
`marl_evo.training.imitation`) reach it, or at ``iterations``,
whichever comes first: so a curriculum that spends steps on scoring trains fewer PPO iterations than
plain training with the same budget, and runs compared at equal steps used equal simulation.
"""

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
from marl_evo.policies.tf_checkpoint import index_path
from marl_evo.threads import limit_threads
from marl_evo.training.checkpoint import export_policy, policy_meta, resume, runner_class
from marl_evo.training.config import (
    check_curriculum,
    check_int,
    config_differences,
    load_training_config,
    resolve_training_config,
    stored_form,
    train_cfg,
)
from marl_evo.training.curriculum import CurriculumTraining, training_steps
from marl_evo.training.evaluation import final_evaluation
from marl_evo.training.features import FeatureCache
from marl_evo.training.imitation import load_start, run_imitation, start_steps
from marl_evo.training.overlap import overlap_runner_class
from marl_evo.training.progress import Progress
from marl_evo.training.slots import CurriculumSlots
from marl_evo.vec_env import CrowdVecEnv

__all__ = ["build_env", "train"]


class _BudgetReached(Exception):
    """Raised after the logging of the iteration that reached the step budget (ends rsl-rl's loop)."""


def build_env(config: Mapping[str, Any], curriculum: Any = None):
    """The training environment of a resolved config (its slots' episodes from ``curriculum``, if any)."""
    return CrowdVecEnv(
        EnvConfig.from_dict(config["env"]),
        config["num_envs"],
        seed=config["seed"],
        observation=config["observation"],
        actions=config["actions"],
        learn_pedestrians=config["learn_pedestrians"],
        map_pool=config["map_pool"] or None,
        prefetch=config.get("prefetch", False),
        slots=None if curriculum is None else CurriculumSlots(curriculum),
        goal=config.get("goal", "goal"),
        guards=tuple(config.get("guards", ())),
    )


def _check_start_checkpoints(resolved: Mapping[str, Any]) -> None:
    """A model's start checkpoint (a TensorFlow prefix: PATH.index beside it) must exist before the run
    folder is written, so a missing one leaves nothing behind."""
    for name in ("actor", "critic"):
        prefix = resolved.get(name, {}).get("checkpoint")
        if prefix and not index_path(prefix).is_file():
            raise ValueError(
                f"[{name}] checkpoint = {prefix!r}: no checkpoint there ({prefix}.index not found); the published "
                "GA3C-CADRL network is read from shared/ga3c_cadrl/network_01900000 beside the repository")


def train(
    config: str | Path | Mapping[str, Any],
    out: str | Path = "runs",
    *,
    iterations: int | None = None,
    name: str | None = None,
    quiet: bool = False,
    evaluate: bool = True,
    stream: Any = None,
    curriculum: str | Path | None = None,
    executor: str = "local",
    workers: int = 0,
    address: str | None = None,
    cache_features: bool = True,
    threads: int | None = None,
) -> Path:
    """Train (or resume) the run of ``config`` in ``out/NAME``; returns the run folder.

    ``config``: a training TOML path or an already resolved dict (then give ``name``). ``iterations``
    overrides the config's total. With ``evaluate``, the finished run is evaluated into evaluation.json.
    ``curriculum`` (a curriculum TOML) overrides the config's ``curriculum``; ``executor``, ``workers``
    and ``address`` say where its scoring episodes run (`marl_evo.executors`; ``workers = 0``: in this
    process), with the same results everywhere. ``cache_features``: compute the model's fixed features
    once per sample (`marl_evo.training.features`); the weights are the same either way. ``threads``
    overrides the config's torch and numba threads (not compared when a run resumes).
    """
    resolved, name = _resolve(config, name, iterations=iterations, threads=threads, curriculum=curriculum)
    stream = stream or sys.stdout
    run_dir = _open_run_folder(Path(out) / name, resolved)
    limit_threads(resolved["threads"])
    torch.manual_seed(resolved["seed"])
    course = (CurriculumTraining(resolved, run_dir, executor=executor, workers=workers, address=address)
              if resolved.get("curriculum") else None)
    env = build_env(resolved, course.curriculum if course else None)
    log_file = open(run_dir / "train.log", "a", encoding="utf-8")
    runner = None
    try:
        runner = _make_runner(resolved, env, run_dir, log_file, course, cache_features)
        done = resume(runner, run_dir, stream)
        imitated = _starting_weights(resolved, runner, run_dir, done, stream, quiet)
        if course is not None:
            course.start(runner, env, done)
            runner.iteration_callbacks.append(course.after_iteration)
        scoring = _outside_steps(course, imitated)
        remaining = _remaining_iterations(resolved, done, scoring)
        if remaining > 0:
            progress = Progress(runner, log_file, stream, resolved["iterations"], quiet, scoring=scoring,
                                budget=resolved.get("total_steps"), scoring_label=_scoring_label(resolved, imitated, course))
            if not quiet:
                print(_start_line(name, runner, env, resolved, done, remaining, run_dir), file=stream, flush=True)
            _learn(runner, resolved, run_dir, log_file, remaining, scoring, progress)
        elif not quiet:
            print(f"train {name}: already at {done} iteration(s), nothing to train", file=stream, flush=True)
    finally:
        if runner is not None and hasattr(runner, "close_learner"):  # overlap = true: its learner process
            runner.close_learner()
        log_file.close()
        env.close()
    if course is not None:
        course.plot(run_dir)
    export_policy(run_dir)
    if evaluate:
        final_evaluation(run_dir, resolved, stream, quiet)
    return run_dir


def _resolve(config: str | Path | Mapping[str, Any], name: str | None, *, iterations: int | None,
             threads: int | None, curriculum: str | Path | None) -> tuple[dict[str, Any], str]:
    """The stored form of the run's config (what config.toml holds), with the command line's overrides,
    and the run's name."""
    if isinstance(config, (str, Path)):
        name = name or Path(config).stem
        resolved = load_training_config(config)
    else:
        if name is None:
            raise ValueError("train(config=dict) needs a run name")
        resolved = resolve_training_config(config)
    if iterations is not None:
        resolved["iterations"] = check_int("command line", "--iterations", iterations, 1)
    if threads is not None:
        resolved["threads"] = check_int("command line", "--threads", threads, 1)
    if curriculum is not None:
        resolved["curriculum"] = str(Path(curriculum).expanduser().resolve())
        check_curriculum("command line", "--curriculum", resolved)
    return stored_form(resolved), name


def _open_run_folder(run_dir: Path, resolved: Mapping[str, Any]) -> Path:
    """The run folder with its config.toml; a folder that holds a run of another config is refused
    (naming the fields that differ) before anything is written."""
    stored_path = run_dir / "config.toml"
    if stored_path.exists():
        diff = config_differences(load_toml(stored_path), resolved)
        if diff:
            raise ValueError(
                f"run folder {str(run_dir)!r} holds a run with a different config (differs in {diff[:8]}); "
                "use another --out, or remove the folder to start over"
            )
    _check_start_checkpoints(resolved)
    run_dir.mkdir(parents=True, exist_ok=True)
    stored_path.write_text(tomli_w.dumps(resolved))
    return run_dir


def _make_runner(resolved: Mapping[str, Any], env: Any, run_dir: Path, log_file: Any, course: Any,
                 cache_features: bool) -> Any:
    """rsl-rl's runner on the environment (its fixed features cached per sample, by default), writing its
    own console output to train.log, with the policy's metadata and the curriculum in its checkpoints."""
    learner_env = FeatureCache.wrap(env, resolved) if cache_features else env
    with contextlib.redirect_stdout(log_file):
        cls = overlap_runner_class() if resolved.get("overlap") else runner_class()
        runner = cls(learner_env, train_cfg(resolved), log_dir=str(run_dir), device="cpu")
        runner.add_git_repo_to_log(str(Path(__file__).resolve()))
    runner.policy = policy_meta(resolved, env)
    if course is not None:
        runner.add_state("curriculum", course.curriculum)
    return runner


def _starting_weights(resolved: Mapping[str, Any], runner: Any, run_dir: Path, done: int, stream: Any,
                      quiet: bool) -> int:
    """A new run's starting actor: a policy file's (``init``), or the imitation phase's (``[teacher]``);
    returns the environment steps that made them (counted in the budget)."""
    if done == 0 and resolved.get("init"):
        load_start(resolved, runner.alg.actor)
    elif done == 0 and resolved.get("teacher"):  # a resumed imitation goes on after its last round
        run_imitation(resolved, run_dir, runner.alg.actor, runner.policy, stream, quiet)
    return start_steps(resolved)


def _outside_steps(course: Any, imitated: int) -> Any:
    """The environment steps outside PPO's own so far (a curriculum's scoring episodes, the starting
    weights'), as a function; None when there are none."""
    if course is None and not imitated:
        return None
    return lambda: (course.scoring_steps if course is not None else 0) + imitated


def _remaining_iterations(resolved: Mapping[str, Any], done: int, scoring: Any) -> int:
    budget = resolved.get("total_steps")
    if budget is not None and training_steps(resolved, done) + (scoring() if scoring else 0) >= budget:
        return 0
    return resolved["iterations"] - done


def _scoring_label(resolved: Mapping[str, Any], imitated: int, course: Any) -> str:
    start = "start" if resolved.get("init") else "imitation"
    return f"scoring + {start}" if imitated and course is not None else (start if imitated else "scoring")


def _start_line(name: str, runner: Any, env: Any, resolved: Mapping[str, Any], done: int, remaining: int,
                run_dir: Path) -> str:
    what = f"resuming at iteration {done}" if done else "starting"
    budget = resolved.get("total_steps")
    limit = f", until {budget:,} environment steps" if budget is not None else ""
    return (f"train {name}: {what}, {remaining} iteration(s) of {runner.cfg['num_steps_per_env']} steps x "
            f"{env.num_envs} agents{limit} -> {run_dir}")


def _learn(runner: Any, resolved: Mapping[str, Any], run_dir: Path, log_file: Any, remaining: int, scoring: Any,
           progress: Progress) -> None:
    """rsl-rl's loop for ``remaining`` iterations (its console output to train.log), ended early at the
    step budget with that iteration's checkpoint, as rsl-rl writes the last one."""
    budget = resolved.get("total_steps")
    if budget is not None:
        _stop_at_budget(runner, resolved, budget, scoring)
    progress.t0 = time.perf_counter()
    with contextlib.redirect_stdout(log_file):
        try:
            runner.learn(remaining)
        except _BudgetReached:
            runner.save(str(run_dir / f"model_{runner.current_learning_iteration}.pt"))
    writer = getattr(runner.logger, "writer", None)
    if writer is not None and hasattr(writer, "flush"):
        writer.flush()


def _stop_at_budget(runner: Any, config: Mapping[str, Any], budget: int, scoring: Any) -> None:
    """End rsl-rl's loop after the logging of the first iteration whose environment steps (training plus
    scoring) reach ``budget``."""
    original = runner.logger.log

    def log(it: int, *args: Any, **kwargs: Any) -> None:
        original(it, *args, **kwargs)
        if training_steps(config, it + 1) + (scoring() if scoring else 0) >= budget:
            raise _BudgetReached

    runner.logger.log = log
