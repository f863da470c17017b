"""Curriculum training: a curriculum (`marl_evo.curriculum`) inside the PPO loop of a training run.

With ``curriculum = "PATH"`` in the training TOML (or ``--curriculum PATH``), the environment's slots
run the configs the curriculum proposes (`CrowdVecEnv` with a curriculum): the run's ``[env]`` gives
every fixed parameter (it replaces the ranges file's ``[fixed]`` table: sensors, time limit, map
family, reward) and the curriculum sets the seven design variables. The loop:

* before the first iteration, ``update(0, scorer)`` (a ranking or first scoring may run), then the
  environment starts its episodes from the curriculum's proposals;
* after every PPO update (rsl-rl's iteration callback, before the iteration's checkpoint),
  ``update(step, scorer)`` with ``step`` = the run's environment steps so far: training steps
  (iterations x ``num_steps_per_env`` x ``num_envs``) plus the curriculum's scoring steps;
* the scorer (`PolicyScorer`) runs a copy of the current actor, deterministic, on the executors:
  in this process (default), on a local process pool (``workers`` > 0) or on Ray, with the same
  outcomes whichever runs it;
* every record goes to ``curriculum.jsonl`` and TensorBoard (`record_scalars`); the curriculum's
  state goes into every checkpoint (``Runner.add_state("curriculum", ...)``), and a resumed run
  truncates the log to the records that state had written, so a killed and resumed run ends with the
  same weights, curriculum state and log as an uninterrupted one.

The curriculum's generator is seeded from the run seed (a child of ``SeedSequence(seed)``, apart from
the episode seed stream).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, EnvConfig
from marl_evo.curriculum import LOG_NAME, CurriculumLog, PolicyScorer, load_curriculum, make_curriculum
from marl_evo.curriculum.plot import plot_curriculum
from marl_evo.policies.registry import TorchPolicy, build_actor

__all__ = ["CurriculumTraining", "curriculum_config", "record_scalars", "training_steps"]


def curriculum_config(config: Mapping[str, Any]) -> Any:
    """The `CurriculumConfig` of a resolved training config: its file, with the run's ``[env]`` as the
    ranges' fixed parameters. A ValueError names the problem (unknown name, bad option, missing file).

    Parsed once per (file, its modification time, ``[env]``): the config's check, the curriculum of the
    run and the imitation phase's episodes all get the same frozen object."""
    path = Path(config["curriculum"])
    try:
        stamp = path.stat().st_mtime_ns
    except OSError:
        stamp = None  # load_curriculum names the missing file
    return _parsed_curriculum(str(path), stamp, EnvConfig.from_dict(config["env"]))


@lru_cache(maxsize=32)
def _parsed_curriculum(path: str, stamp: int | None, base: EnvConfig) -> Any:
    parsed = load_curriculum(path)
    try:
        ranges = dataclasses.replace(parsed.ranges, base=base)
    except ValueError as exc:
        raise ValueError(f"the ranges {parsed.ranges_path} do not fit the run's [env]: {exc}") from None
    return dataclasses.replace(parsed, ranges=ranges)


def training_steps(config: Mapping[str, Any], iterations: int) -> int:
    """Environment steps of ``iterations`` PPO iterations (each of every simulated environment)."""
    return int(iterations) * int(config["runner"]["num_steps_per_env"]) * int(config["num_envs"])


def record_scalars(record: Mapping[str, Any]) -> dict[str, float]:
    """The TensorBoard scalars of one ``curriculum.jsonl`` record: each variable's level (0 easiest, 1
    hardest step; a population's mean), the training PerfScore and success since the last record, the
    gate and its window, the population's spread per variable (interquartile range and median), and the
    step counts (total, scoring)."""
    out: dict[str, float] = {}

    def put(tag: str, value: Any) -> None:
        if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
            out[tag] = float(value)

    for name in DESIGN_VARIABLES:
        put(f"Curriculum/level/{name}", (record.get("levels") or {}).get(name))
        q = (record.get("spread") or {}).get(name)
        if q is not None and len(q) == 5:
            put(f"Curriculum/spread/{name}", q[3] - q[1])
            put(f"Curriculum/median/{name}", q[2])
    train = record.get("train") or {}
    put("Curriculum/train_perfscore", train.get("perfscore"))
    put("Curriculum/train_success", train.get("success"))
    put("Curriculum/gate", record.get("gate"))
    window = record.get("window") or {}
    put("Curriculum/window_mean", window.get("mean"))
    put("Curriculum/window_lower", window.get("lower"))
    fitness = record.get("fitness")
    if isinstance(fitness, Mapping):
        put("Curriculum/fitness_mean", fitness.get("mean"))
        put("Curriculum/fitness_max", fitness.get("max"))
    put("Curriculum/total_steps", record.get("step"))
    put("Curriculum/scoring_steps", record.get("scoring_steps"))
    put("Curriculum/scoring_episodes", record.get("scoring_episodes"))
    return out


class CurriculumTraining:
    """The curriculum of one training run: built from its resolved config, driven by `start` (once,
    after a resume) and `after_iteration` (rsl-rl's iteration callback)."""

    def __init__(self, config: Mapping[str, Any], run_dir: Path, *, executor: str = "local", workers: int = 0,
                 address: str | None = None) -> None:
        self.config = config
        seed = np.random.SeedSequence(int(config["seed"])).spawn(1)[0]
        self.curriculum = make_curriculum(curriculum_config(config), seed)
        self.log = CurriculumLog(Path(run_dir) / LOG_NAME)
        self.scorer = PolicyScorer("untrained", executor=executor, workers=workers, address=address)
        self.pending: list[tuple[int, dict[str, Any]]] = []  # records not yet in TensorBoard
        self._actor: Any = None

    @property
    def scoring_steps(self) -> int:
        return int(self.curriculum.scoring_steps)

    def total_steps(self, iterations: int) -> int:
        """The run's environment steps after ``iterations`` iterations: training plus scoring so far."""
        return training_steps(self.config, iterations) + self.scoring_steps

    def start(self, runner: Any, env: Any, done: int) -> None:
        """After resuming ``done`` iterations (0: a fresh run): the log cut to the records the state had
        written; a fresh run makes its first update and starts the environment's episodes."""
        self.log.truncate(self.curriculum.records)
        if done == 0:
            self._update(runner, 0, 0)
            env.reset()

    def after_iteration(self, runner: Any, it: int, loss_dict: dict, stats_dict: dict) -> None:
        """rsl-rl's iteration callback: the curriculum's update after iteration ``it``'s PPO update."""
        self._update(runner, it + 1, self.total_steps(it + 1))
        writer = getattr(runner.logger, "writer", None)
        if writer is not None:
            for iteration, record in self.pending:
                for tag, value in record_scalars(record).items():
                    writer.add_scalar(tag, value, iteration)
            self.pending.clear()

    def _update(self, runner: Any, iteration: int, step: int) -> None:
        self.scorer.set_policy(self.policy(runner))
        record = self.curriculum.update(step, self.scorer)
        if record is not None:
            self.log.append(record)
            self.pending.append((iteration, record))

    def policy(self, runner: Any) -> Any:
        """The current actor as a deterministic policy: a second actor of the same class holding a copy
        of the weights (scoring never touches the training actor's mode or weights; it is built once,
        with torch's RNG forked, so building it draws nothing from the run's random stream)."""
        import torch

        if self._actor is None:
            with torch.random.fork_rng(devices=[]):
                self._actor = build_actor(runner.policy)
        self._actor.load_state_dict(runner.alg.actor.state_dict())
        return TorchPolicy("training", self._actor, runner.policy)

    def plot(self, run_dir: Path) -> Path | None:
        """``curriculum.png`` from the run's log (None when it holds no record)."""
        if not self.log.path.is_file() or not self.log.path.read_text(encoding="utf-8").strip():
            return None
        return plot_curriculum(run_dir)
