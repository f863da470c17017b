"""Evaluation plans: many (config, robot policy, pedestrian controller) points, cut into chunks.

A point is one setting to evaluate; a `Protocol` says how many episodes each point gets and on which
maps: episode k (k = 0 .. episodes - 1) has seed ``seed + k`` and, with ``maps = M``, runs on map
number k mod M of the point's config (the paper's "500 maps, 5000 iterations": M = 500 maps, 5000
episodes). Every point uses the same seeds, so points that differ in one variable are compared on the
same robot starts, goals and pedestrian draws (common random numbers).

`run_plan` cuts every point into chunks of whole maps (all episodes of a block of maps, so a worker
builds each map once and reuses it from the map cache), runs them with `marl_evo.executors.run_chunks`
(in-process, a local process pool or Ray; resumable through a chunk store in an output folder) and
gives every point's episode records in episode order. The records, and every figure computed from
them, are the same whatever the executor and the number of workers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from marl_evo.config import EnvConfig
from marl_evo.evaluation.rollout import EpisodeRecord, limit_threads, run_seeds
from marl_evo.executors import ChunkStore, fingerprint, run_chunks
from marl_evo.policies.registry import ORACLE, RobotPolicy, behaviour_version, load, split_navigator
from marl_evo.world.scenario import SCRIPTED_WALKERS

__all__ = ["EvalPoint", "Protocol", "check_points", "make_chunks", "run_chunk", "run_plan"]

CHUNK_FILE = "chunks.jsonl"


@dataclass(frozen=True)
class EvalPoint:
    """One setting: the robot's policy spec among pedestrians in ``config``.

    ``pedestrians`` is a spec that drives every pedestrian (a scripted walker name such as "linear",
    a classical model such as "social_force", or a learned policy); None keeps the config's scripted
    mix (its ``pedestrian_policy`` fraction of circle and random walkers, the rest linear).
    """

    key: str
    config: EnvConfig
    robot: str
    pedestrians: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {"key": self.key, "config": self.config.to_dict(), "robot": self.robot, "pedestrians": self.pedestrians}
        version = behaviour_version(self.robot)
        if version != 1:  # a changed planner's stored chunks are not its own (earlier stores keep their key)
            out["robot_version"] = version
        return out


@dataclass(frozen=True)
class Protocol:
    """How every point is evaluated.

    Attributes:
        episodes: episodes per point; episode k has seed ``seed + k``.
        maps: episode k runs on map k mod ``maps`` of the point's config; None: every episode on the
            map its own seed draws (``map_pool`` None) or one drawn from ``map_pool`` cached maps.
        end_on_collision: end episodes at the first collision, as training does (the PerfScore a training
            episode gets); False counts collision events and lets the robot go on to the time limit.
        num_envs: episodes simulated side by side in one chunk.
        chunk_episodes: about how many episodes one chunk holds (whole maps per chunk).
    """

    episodes: int
    maps: int | None = None
    seed: int = 0
    end_on_collision: bool = False
    num_envs: int = 128
    chunk_episodes: int = 512
    map_pool: int | None = None

    def __post_init__(self) -> None:
        for name in ("episodes", "num_envs", "chunk_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} = {value!r}: expected a positive integer")
        for name in ("maps", "map_pool"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"{name} = {value!r}: expected a positive integer (or none)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed = {self.seed!r}: expected a non-negative integer")
        if self.maps is not None and self.map_pool is not None:
            raise ValueError("give maps (episode k on map k mod maps) or map_pool (random draws), not both")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Protocol:
        return cls(**dict(data))


# ------------------------------------------------------------------------------------------ checks
def check_points(points: Sequence[EvalPoint]) -> dict[str, RobotPolicy]:
    """Fail early, before any episode runs: no points, duplicate keys, or a policy spec that does not
    load (unknown name, missing or corrupt checkpoint, observation that does not fit a config).
    Returns the loaded policies by spec."""
    if not points:
        raise ValueError("nothing to evaluate: the set of configs (points) is empty")
    keys = [p.key for p in points]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"evaluation points must have distinct keys; repeated: {dup}")
    loaded: dict[str, RobotPolicy] = {}
    for p in points:
        if not isinstance(p.config, EnvConfig):
            raise TypeError(f"point {p.key!r}: config must be an EnvConfig, got {type(p.config).__name__}")
        for spec in (p.robot, p.pedestrians):
            if spec is None:
                continue
            policy = load(spec, p.config)  # raises ValueError naming the spec
            loaded.setdefault(spec, policy)
        _check_oracle(p.robot, p.pedestrians)
    return loaded


def _check_oracle(robot: str, pedestrians: str | None) -> None:
    """The oracle drives the walkers' known future: pedestrians that may react to the robot have none."""
    if split_navigator(robot)[1] == ORACLE and pedestrians is not None and pedestrians not in SCRIPTED_WALKERS:
        raise ValueError(
            f"robot {robot!r} knows the pedestrians' future, which pedestrians driven by {pedestrians!r} do not "
            f"have (they may react to the robot): give the oracle scripted walkers {sorted(SCRIPTED_WALKERS)} "
            "or the config's mix")


# ------------------------------------------------------------------------------------------ chunks
def make_chunks(points: Sequence[EvalPoint], protocol: Protocol) -> dict[str, dict[str, Any]]:
    """Chunk key -> task. A chunk holds every episode of a block of maps of one point, map-major
    (all episodes of a map one after the other), about ``chunk_episodes`` episodes."""
    e = protocol.episodes
    m = protocol.maps if protocol.maps is not None else e  # no map assignment: blocks of episodes
    per_map = math.ceil(e / m)
    block = max(1, protocol.chunk_episodes // per_map)
    chunks: dict[str, dict[str, Any]] = {}
    for i, point in enumerate(points):
        for c, first in enumerate(range(0, min(m, e), block)):
            maps = range(first, min(first + block, m, e))
            episodes = [k for map_id in maps for k in range(map_id, e, m)]
            chunks[f"{i:04d}/{c:05d}"] = {
                "point": i,
                "config": point.config.to_dict(),
                "robot": point.robot,
                "pedestrians": point.pedestrians,
                "episodes": episodes,
                "seeds": [protocol.seed + k for k in episodes],
                "maps": None if protocol.maps is None else [k % protocol.maps for k in episodes],
                "map_pool": protocol.map_pool,
                "end_on_collision": protocol.end_on_collision,
                "num_envs": protocol.num_envs,
            }
    return chunks


@lru_cache(maxsize=16)
def cached_policy(spec: str, config: EnvConfig) -> RobotPolicy:
    """The policy of ``spec`` for episodes of ``config`` (its sensors, and its sensing: noise and
    velocity estimates wrap the policy)."""
    return load(spec, config)


def run_chunk(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run one chunk (in any process): its episodes' records as JSON-ready dicts, in the chunk's order.

    The process runs torch and numba on one thread each from here on (see `limit_threads`): parallelism
    comes from processes, and numba's and torch's thread pools spinning against each other on a busy
    machine made evaluation several times slower."""
    limit_threads(1)
    config = EnvConfig.from_dict(task["config"])
    robot = cached_policy(task["robot"], config)
    peds = None
    if task["pedestrians"] is not None:
        peds = cached_policy(task["pedestrians"], config)
    records = run_seeds(
        config, robot, task["seeds"], map_indices=task["maps"], pedestrian_policy=peds,
        num_envs=task["num_envs"], map_pool=task["map_pool"], end_on_collision=task["end_on_collision"],
    )
    return {"episodes": task["episodes"], "records": [r.to_dict() for r in records]}


def plan_settings(points: Sequence[EvalPoint], protocol: Protocol) -> dict[str, Any]:
    """Everything that determines a plan's results (its store's fingerprint)."""
    return {"points": [p.to_dict() for p in points], "protocol": protocol.to_dict()}


def run_plan(
    points: Sequence[EvalPoint],
    protocol: Protocol,
    *,
    executor: str = "local",
    workers: int | None = 0,
    address: str | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
    desc: str = "episodes",
    retries: int = 3,
    chunk_fn=run_chunk,
) -> dict[str, list[EpisodeRecord]]:
    """Every point's records in episode order (key -> records). With ``out_dir``, finished chunks are
    saved to ``out_dir/chunks.jsonl`` as they complete and a rerun resumes from them."""
    check_points(points)
    chunks = make_chunks(points, protocol)
    store = None
    if out_dir is not None:
        store = ChunkStore(Path(out_dir) / CHUNK_FILE, fingerprint(plan_settings(points, protocol)))
    results = run_chunks(
        chunk_fn, chunks, executor=executor, workers=workers, address=address, store=store, retries=retries,
        weights={k: len(v["episodes"]) for k, v in chunks.items()}, progress=progress, desc=desc, unit="ep",
    )
    by_point: list[dict[int, EpisodeRecord]] = [{} for _ in points]
    for key, task in chunks.items():
        result = results[key]
        for k, rec in zip(result["episodes"], result["records"]):
            by_point[task["point"]][int(k)] = EpisodeRecord.from_dict(rec)
    out: dict[str, list[EpisodeRecord]] = {}
    for point, records in zip(points, by_point):
        if sorted(records) != list(range(protocol.episodes)):
            raise RuntimeError(f"point {point.key!r}: episodes missing from the results")
        out[point.key] = [records[k] for k in range(protocol.episodes)]
    return out
