"""The real scorer: scoring episodes of a policy through the batched evaluation and the executors.

`PolicyScorer(policy)` runs ``episodes_per_config`` episodes on each config with seeds ``seed ..
seed + episodes_per_config - 1`` (the same seeds for every config, so configs are compared on the
same starts, goals and crowds), ending episodes at the first collision as training does (the
PerfScore a training episode would get). Each config is one chunk of `marl_evo.executors.run_chunks`:
in this process (``workers = 0``, the default), on a local process pool, or on Ray; each chunk runs
`marl_evo.evaluation.rollout.run_seeds` on one torch and one numba thread, so the outcomes are the
same whichever executor runs them.

The policy is a spec (loaded in each worker), a `RobotPolicy` from `marl_evo.policies.load` (a
trained actor travels as its description and weights, so the training loop can hand over the
current weights every time), or a callable ``obs [M, D] -> actions [M, 2]`` (it must pickle to run
off this process). ``steps`` counts the environment steps the scorer has used.

A seed whose agents cannot be placed apart in a config (`PlacementError`: some seeds of a crowded
small room) is replaced by the next seeds after the block that can (`placeable_seeds`), so scoring a
config never fails for one unlucky draw; the outcomes are still in seed order, whichever runs them.
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.curriculum.base import EpisodeOutcome
from marl_evo.evaluation.rollout import EpisodeRecord, run_seeds
from marl_evo.executors import run_chunks
from marl_evo.policies.registry import RobotPolicy, TorchPolicy, build_actor, load
from marl_evo.threads import current_threads, limit_threads, restore_threads
from marl_evo.world.placement import PlacementError
from marl_evo.world.scenario import build_scenario

__all__ = ["CallablePolicy", "PolicyScorer", "placeable_seeds", "score_chunk"]

PLACEMENT_TRIES = 20
"""Replacement seeds tried per unplaceable seed before the error is raised."""


class CallablePolicy(RobotPolicy):
    """Any callable obs -> actions as a robot policy reading observations of kind ``observation``."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], observation: str = "full", spec: str = "callable") -> None:
        self.fn = fn
        self.observation = observation
        self.spec = spec

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.fn(obs)


def _portable(policy: Any) -> dict[str, Any]:
    """What travels to a worker: a spec, a trained actor's description and weights, or the object."""
    if isinstance(policy, str):
        return {"spec": policy}
    if isinstance(policy, TorchPolicy):
        weights = {k: v.detach().cpu().numpy().copy() for k, v in policy.actor.state_dict().items()}
        digest = hashlib.sha256(pickle.dumps((policy.meta, weights))).hexdigest()[:16]
        return {"torch": {"spec": policy.spec, "meta": policy.meta, "weights": weights, "digest": digest}}
    if isinstance(policy, CallablePolicy) or (isinstance(policy, RobotPolicy) and not policy.spec):
        return {"object": policy}
    if isinstance(policy, RobotPolicy):  # scripted, GA3C-CADRL, navigator: loaded again from its spec
        return {"spec": policy.spec}
    if callable(policy):
        return {"object": CallablePolicy(policy)}
    raise TypeError(f"scorer policy: expected a spec, a RobotPolicy or a callable, got {type(policy).__name__}")


_CACHE: dict[str, RobotPolicy] = {}


def _materialise(portable: dict[str, Any], config: EnvConfig) -> RobotPolicy:
    if "object" in portable:
        return portable["object"]
    if "spec" in portable:
        return load(portable["spec"], config)
    t = portable["torch"]
    policy = _CACHE.get(t["digest"])
    if policy is None:
        import torch

        actor = build_actor(t["meta"])
        actor.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in t["weights"].items()})
        policy = TorchPolicy(t["spec"], actor, t["meta"])
        _CACHE.clear()  # one set of weights at a time: the newest
        _CACHE[t["digest"]] = policy
    return policy


def score_chunk(task: dict[str, Any]) -> list[dict[str, Any]]:
    """One config's scoring episodes (in any process), as plain records in seed order."""
    limit_threads(1)
    config = EnvConfig.from_dict(task["config"])
    policy = task["local"] if task.get("local") is not None else _materialise(task["policy"], config)
    seeds = list(task["seeds"])
    for attempt in range(2):
        try:
            records = run_seeds(config, policy, seeds, num_envs=task["num_envs"], map_pool=task["map_pool"],
                                end_on_collision=task["end_on_collision"])
            break
        except PlacementError:
            if attempt:
                raise
            seeds = placeable_seeds(config, seeds, task["map_pool"])
    return [r.to_dict() for r in records]


def placeable_seeds(config: EnvConfig, seeds: Sequence[int], map_pool: int | None = None) -> list[int]:
    """``seeds`` with every seed whose agents cannot be placed apart in ``config`` replaced by the next
    seed after the block that can (in order, `PLACEMENT_TRIES` tries each)."""
    out, spare = [], max(seeds) + 1
    for seed in seeds:
        for attempt in range(PLACEMENT_TRIES):
            try:
                build_scenario(config, int(seed), map_pool=map_pool)
                break
            except PlacementError:
                if attempt == PLACEMENT_TRIES - 1:
                    raise
                seed, spare = spare, spare + 1
        out.append(int(seed))
    return out


class PolicyScorer:
    """A `Scorer` that runs ``policy`` (module docstring); ``steps`` counts its environment steps."""

    def __init__(
        self,
        policy: str | RobotPolicy | Callable[[np.ndarray], np.ndarray],
        *,
        executor: str = "local",
        workers: int = 0,
        address: str | None = None,
        num_envs: int = 16,
        end_on_collision: bool = True,
        map_pool: int | None = None,
    ) -> None:
        self.policy = policy
        self.executor = executor
        self.workers = workers
        self.address = address
        self.num_envs = num_envs
        self.end_on_collision = end_on_collision
        self.map_pool = map_pool
        self.steps = 0
        self.episodes = 0

    def set_policy(self, policy: str | RobotPolicy | Callable[[np.ndarray], np.ndarray]) -> None:
        """Score with another policy from now on (the training loop's current weights)."""
        self.policy = policy

    def __call__(self, configs: Sequence[EnvConfig], episodes_per_config: int, seed: int) -> list[list[EpisodeOutcome]]:
        configs = list(configs)
        if isinstance(episodes_per_config, bool) or not isinstance(episodes_per_config, int) or episodes_per_config < 1:
            raise ValueError(f"episodes_per_config = {episodes_per_config!r}: expected a positive integer")
        inline = self.executor == "local" and self.workers == 0
        local = None
        if inline:
            local = self.policy if isinstance(self.policy, RobotPolicy) else None
            if local is None and callable(self.policy) and not isinstance(self.policy, str):
                local = CallablePolicy(self.policy)
        portable = None if local is not None else _portable(self.policy)
        seeds = list(range(int(seed), int(seed) + episodes_per_config))
        tasks = {
            f"{i:05d}": {"config": c.to_dict(), "policy": portable, "local": local, "seeds": seeds,
                         "num_envs": min(self.num_envs, episodes_per_config), "map_pool": self.map_pool,
                         "end_on_collision": self.end_on_collision}
            for i, c in enumerate(configs)
        }
        saved = current_threads() if inline else None
        try:
            results = run_chunks(score_chunk, tasks, executor=self.executor, workers=self.workers, address=self.address)
        finally:
            if saved is not None:  # in this process: give the training loop its threads back
                restore_threads(saved)
        out = []
        for (key, _), config in zip(tasks.items(), configs):
            per = []
            for rec in results[key]:
                r = EpisodeRecord.from_dict(rec)
                per.append(EpisodeOutcome.from_record(r, config))
                self.steps += r.steps
                self.episodes += 1
            out.append(per)
        return out
