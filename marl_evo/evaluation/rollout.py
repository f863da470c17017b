"""Batched evaluation rollouts: run a policy over seeded episodes and summarise them with intervals.

Episode k of an evaluation uses seed ``seed + k``; each episode depends only on (config, seed), so
the results do not depend on how many environments run side by side. Evaluation never ends an
episode at a collision (``end_on_collision`` is forced off): it counts collision *events* (entering
contact with a wall, entering overlap with another agent) and lets the robot go on, until it reaches
its goal or the time limit.

Outcomes per episode: ``reached`` (the goal within the time limit), ``success`` (reached without any
collision event: what a benchmark that ends episodes at the first collision, such as
gym-collision-avoidance, counts as a success), collision events, timeout (not reached), steps and
the episode PerfScore. Rates come with 95% Wilson intervals, means with 95% t intervals.

Each record also holds the time to the goal, the path length, the PerfScore's terms (goal, wall,
pedestrian), the smallest clearance to walls and to other agents over the episode, and the time spent
within `NEAR_DISTANCE` (0.3 m, PerfScore's pedestrian distance) of another agent; on request, the
trajectory of every agent. `run_seeds` runs any list of seeds, each optionally on a given map number
of the config's map pool, and can end episodes at the first collision as training does
(``end_on_collision=True``: the PerfScore a training episode would get).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.policies.registry import RobotPolicy, load
from marl_evo.simulation import CrowdSimulation
from marl_evo.stats import mean_interval, wilson_interval
from marl_evo.threads import limit_threads
from marl_evo.world.state import ROBOT

__all__ = [
    "NEAR_DISTANCE",
    "EpisodeRecord",
    "Trajectory",
    "evaluate",
    "limit_threads",
    "mean_interval",
    "run_episodes",
    "run_seeds",
    "summarize",
    "wilson_interval",
]

NEAR_DISTANCE = 0.3
"""Clearance [m] to another agent counted as "near" (PerfScore's pedestrian distance)."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One episode's states: every agent's positions and headings at steps 0..T (robot first)."""

    positions: np.ndarray  # [T + 1, n, 2]
    headings: np.ndarray  # [T + 1, n]
    radius: np.ndarray  # [n]
    goal: np.ndarray  # [2] the robot's goal
    walls: np.ndarray  # [K, 4]
    controllers: tuple[str, ...]  # controller name of every agent


@dataclass(frozen=True)
class EpisodeRecord:
    """What one evaluation episode gave (the robot's view).

    Times are in seconds, lengths and clearances in metres; a clearance is inf where there was nothing
    to keep clear of (no other agent). ``goal_term + wall_term + pedestrian_term == perfscore`` up to
    rounding.
    """

    seed: int
    reached: bool
    steps: int
    wall_collisions: int
    pedestrian_collisions: int
    perfscore: float
    map_index: int | None = None
    time_to_goal: float | None = None
    path_length: float = 0.0
    goal_term: float = 0.0
    wall_term: float = 0.0
    pedestrian_term: float = 0.0
    min_static_clearance: float = math.inf
    min_dynamic_clearance: float = math.inf
    near_time: float = 0.0
    trajectory: Trajectory | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (no trajectory; an infinite clearance becomes None)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "trajectory"}
        for name in ("min_static_clearance", "min_dynamic_clearance"):
            if math.isinf(out[name]):
                out[name] = None
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EpisodeRecord:
        d = dict(data)
        d.pop("success", None)
        for name in ("min_static_clearance", "min_dynamic_clearance"):
            if d.get(name, math.inf) is None:
                d[name] = math.inf
        return cls(**d)

    @property
    def collisions(self) -> int:
        return self.wall_collisions + self.pedestrian_collisions

    @property
    def success(self) -> bool:
        return self.reached and self.collisions == 0

    @property
    def timeout(self) -> bool:
        return not self.reached


def _as_policy(policy: RobotPolicy | str, config: EnvConfig) -> RobotPolicy:
    return policy if isinstance(policy, RobotPolicy) else load(policy, config)


def run_episodes(
    config: EnvConfig,
    policy: RobotPolicy | str,
    episodes: int,
    seed: int = 0,
    *,
    pedestrian_policy: RobotPolicy | str | None = None,
    num_envs: int = 16,
    map_pool: int | None = None,
    end_on_collision: bool = False,
    record_trajectories: bool = False,
) -> list[EpisodeRecord]:
    """Episodes with seeds ``seed .. seed + episodes - 1``, the robot driven by ``policy``.

    ``pedestrian_policy`` drives every pedestrian instead of the config's scripted walkers (each with a
    goal of its own); None keeps the config's walkers. ``map_pool`` as in `CrowdSimulation` (None: every
    episode draws its own map). Records come back in seed order. See `run_seeds` for the rest.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: expected a positive integer")
    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed = {seed!r}: expected a non-negative integer")
    return run_seeds(
        config, policy, list(range(seed, seed + episodes)), pedestrian_policy=pedestrian_policy,
        num_envs=num_envs, map_pool=map_pool, end_on_collision=end_on_collision,
        record_trajectories=record_trajectories,
    )


def run_seeds(
    config: EnvConfig,
    policy: RobotPolicy | str,
    seeds: Sequence[int],
    *,
    map_indices: Sequence[int] | None = None,
    pedestrian_policy: RobotPolicy | str | None = None,
    num_envs: int = 16,
    map_pool: int | None = None,
    end_on_collision: bool = False,
    record_trajectories: bool = False,
) -> list[EpisodeRecord]:
    """One episode per seed (distinct, non-negative), batched ``num_envs`` at a time; records in the
    order of ``seeds``.

    ``map_indices`` (one per seed) runs episode i on cached map number ``map_indices[i]`` of the config
    (see `marl_evo.world.scenario.map_for`) instead of the map its seed draws. ``end_on_collision``
    ends an episode at its first collision, as training does (default: count collision events and go
    on). ``record_trajectories`` keeps every agent's positions in ``EpisodeRecord.trajectory``.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: expected at least one seed")
    if min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError("seeds: expected distinct non-negative integers")
    if map_indices is not None:
        map_indices = [int(m) for m in map_indices]
        if len(map_indices) != len(seeds) or (map_indices and min(map_indices) < 0):
            raise ValueError(f"map_indices: expected {len(seeds)} non-negative integers, one per seed")
    if not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs = {num_envs!r}: expected a positive integer")
    config = config.replace(end_on_collision=bool(end_on_collision))
    robot = _as_policy(policy, config)
    controllers = {robot.controller_key: robot.as_controller()}
    ped_key = None
    if pedestrian_policy is not None:
        peds = _as_policy(pedestrian_policy, config)
        ped_key = peds.controller_key
        if ped_key not in controllers:  # the same spec shares one controller: one batched call per step
            controllers[ped_key] = peds.as_controller()
    episodes = len(seeds)
    e = min(num_envs, episodes)
    sim = CrowdSimulation(
        config, e, controllers=controllers, robot_controller=robot.controller_key,
        pedestrian_controller=ped_key, map_pool=map_pool,
    )
    dt = config.dt
    slot_item = np.arange(e)  # which entry of seeds each slot runs
    sim.reset(seeds[:e], None, None if map_indices is None else map_indices[:e])
    upcoming = e
    running = np.ones(e, bool)
    acc = {name: np.zeros(e) for name in ("perfscore", "goal", "wall", "pedestrian", "path", "near")}
    walls = np.zeros(e, np.int64)
    peds_hit = np.zeros(e, np.int64)
    min_static = sim.state.static_clearance[:, ROBOT].copy()
    min_dynamic = sim.state.pair_clearance[:, ROBOT].min(axis=1)
    buffer = _TrajectoryBuffer(sim, config.max_steps) if record_trajectories else None
    records: dict[int, EpisodeRecord] = {}
    while running.any():
        result = sim.step()
        state = sim.state
        score = result.score
        acc["perfscore"] += np.where(running, score.perfscore[:, ROBOT], 0.0)
        acc["goal"] += np.where(running, score.goal[:, ROBOT], 0.0)
        acc["wall"] += np.where(running, score.wall[:, ROBOT], 0.0)
        acc["pedestrian"] += np.where(running, score.pedestrian[:, ROBOT], 0.0)
        acc["path"] += np.where(running, np.hypot(state.vel[:, ROBOT, 0], state.vel[:, ROBOT, 1]) * dt, 0.0)
        dynamic = result.dynamic_clearance[:, ROBOT]
        acc["near"] += np.where(running & (dynamic <= NEAR_DISTANCE), dt, 0.0)
        min_static = np.where(running, np.minimum(min_static, state.static_clearance[:, ROBOT]), min_static)
        min_dynamic = np.where(running, np.minimum(min_dynamic, dynamic), min_dynamic)
        walls += result.wall_collision[:, ROBOT] & running
        peds_hit += result.pedestrian_collision[:, ROBOT] & running
        if buffer is not None:
            buffer.record(running)
        finished = np.flatnonzero(result.done[:, ROBOT] & running)
        if len(finished) == 0:
            continue
        for env in finished:
            item = int(slot_item[env])
            reached = bool(sim.reached_ever[env, ROBOT])
            steps = int(state.step_count[env])
            records[item] = EpisodeRecord(
                seed=seeds[item],
                reached=reached,
                steps=steps,
                wall_collisions=int(walls[env]),
                pedestrian_collisions=int(peds_hit[env]),
                perfscore=float(acc["perfscore"][env]),
                map_index=None if map_indices is None else map_indices[item],
                time_to_goal=steps * dt if reached else None,
                path_length=float(acc["path"][env]),
                goal_term=float(acc["goal"][env]),
                wall_term=float(acc["wall"][env]),
                pedestrian_term=float(acc["pedestrian"][env]),
                min_static_clearance=float(min_static[env]),
                min_dynamic_clearance=float(min_dynamic[env]),
                near_time=float(acc["near"][env]),
                trajectory=None if buffer is None else buffer.take(int(env), steps),
            )
        fresh = finished[: max(0, episodes - upcoming)]
        running[finished[len(fresh) :]] = False
        if len(fresh):
            slot_item[fresh] = np.arange(upcoming, upcoming + len(fresh))
            upcoming += len(fresh)
            sim.reset(
                [seeds[i] for i in slot_item[fresh]], fresh,
                None if map_indices is None else [map_indices[i] for i in slot_item[fresh]],
            )
            for value in acc.values():
                value[fresh] = 0.0
            walls[fresh] = 0
            peds_hit[fresh] = 0
            min_static[fresh] = sim.state.static_clearance[fresh, ROBOT]
            min_dynamic[fresh] = sim.state.pair_clearance[fresh, ROBOT].min(axis=1)
            if buffer is not None:
                buffer.start(fresh)
    return [records[i] for i in range(episodes)]


class _TrajectoryBuffer:
    """Positions and headings of every slot's agents at every step, written in one array op per step."""

    def __init__(self, sim: CrowdSimulation, max_steps: int) -> None:
        self.sim = sim
        e, n = sim.num_envs, sim.num_agents
        self.pos = np.zeros((e, max_steps + 1, n, 2))
        self.heading = np.zeros((e, max_steps + 1, n))
        self.start(np.arange(e))

    def _fit(self) -> None:
        n = self.sim.num_agents
        if self.pos.shape[2] < n:  # the batch grew to fit a larger episode
            grow = n - self.pos.shape[2]
            self.pos = np.pad(self.pos, ((0, 0), (0, 0), (0, grow), (0, 0)))
            self.heading = np.pad(self.heading, ((0, 0), (0, 0), (0, grow)))

    def start(self, envs: np.ndarray) -> None:
        self._fit()
        s = self.sim.state
        n = s.num_agents
        self.pos[envs, 0, :n] = s.pos[envs]
        self.heading[envs, 0, :n] = s.heading[envs]

    def record(self, running: np.ndarray) -> None:
        s = self.sim.state
        envs = np.flatnonzero(running)
        steps = np.minimum(s.step_count[envs], self.pos.shape[1] - 1)
        n = s.num_agents
        self.pos[envs, steps, :n] = s.pos[envs]
        self.heading[envs, steps, :n] = s.heading[envs]

    def take(self, env: int, steps: int) -> Trajectory:
        s = self.sim.state
        n = int(s.present[env].sum())
        return Trajectory(
            positions=self.pos[env, : steps + 1, :n].copy(),
            headings=self.heading[env, : steps + 1, :n].copy(),
            radius=s.radius[env, :n].copy(),
            goal=s.goal[env, ROBOT].copy(),
            walls=s.walls[env, : s.n_walls[env]].copy(),
            controllers=tuple(self.sim.controller_names[env][:n]),
        )


# ---------------------------------------------------------------------------------------- statistics
def _rate(flags: Sequence[bool]) -> dict[str, float]:
    k, n = int(sum(flags)), len(flags)
    low, high = wilson_interval(k, n)
    return {"rate": k / n if n else math.nan, "low": low, "high": high, "count": k}


def _mean(values: Sequence[float], floor: float | None = None) -> dict[str, float]:
    """The mean with its t interval; ``floor``: the least value the mean can take (a count's 0), where
    the interval is cut (a t interval of a skewed count can reach below it)."""
    m, low, high = mean_interval(values)
    if floor is not None and low < floor:
        low = floor
    return {"mean": m, "low": low, "high": high}


def summarize(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """Rates (Wilson 95%) and means (t 95%; a count's interval cut at 0) over the episodes."""
    r = list(records)
    reached = [x for x in r if x.reached]
    return {
        "episodes": len(r),
        "success": _rate([x.success for x in r]),
        "reached": _rate([x.reached for x in r]),
        "timeout": _rate([x.timeout for x in r]),
        "any_collision": _rate([x.collisions > 0 for x in r]),
        "any_wall_collision": _rate([x.wall_collisions > 0 for x in r]),
        "any_pedestrian_collision": _rate([x.pedestrian_collisions > 0 for x in r]),
        "wall_collisions_per_episode": _mean([x.wall_collisions for x in r], floor=0.0),
        "pedestrian_collisions_per_episode": _mean([x.pedestrian_collisions for x in r], floor=0.0),
        "perfscore": _mean([x.perfscore for x in r]),
        "steps": _mean([x.steps for x in r]),
        "steps_to_goal": _mean([x.steps for x in reached]) if reached else None,
        "collisions_per_episode": _mean([x.collisions for x in r], floor=0.0),
        "time_to_goal": _mean([x.time_to_goal for x in reached]) if reached else None,
        "path_length": _mean([x.path_length for x in r]),
        "goal_term": _mean([x.goal_term for x in r]),
        "wall_term": _mean([x.wall_term for x in r]),
        "pedestrian_term": _mean([x.pedestrian_term for x in r]),
        "min_static_clearance": _clearance([x.min_static_clearance for x in r]),
        "min_dynamic_clearance": _clearance([x.min_dynamic_clearance for x in r]),
        "near_time": _mean([x.near_time for x in r]),
    }


def _clearance(values: Sequence[float]) -> dict[str, float] | None:
    """Mean of the episodes' smallest clearances (those with something to keep clear of) and the smallest."""
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return None
    return dict(_mean(finite), min=float(min(finite)), episodes=len(finite))


def evaluate(
    config: EnvConfig,
    policy: RobotPolicy | str,
    episodes: int,
    seed: int = 0,
    *,
    pedestrian_policy: RobotPolicy | str | None = None,
    num_envs: int = 16,
    map_pool: int | None = None,
) -> dict[str, Any]:
    """`run_episodes` plus `summarize`, as a JSON-ready report (settings, summary, every episode)."""
    robot = _as_policy(policy, config.replace(end_on_collision=False))
    peds = None if pedestrian_policy is None else _as_policy(pedestrian_policy, config.replace(end_on_collision=False))
    records = run_episodes(
        config, robot, episodes, seed, pedestrian_policy=peds, num_envs=num_envs, map_pool=map_pool
    )
    return {
        "policy": robot.spec,
        "pedestrian_policy": None if peds is None else peds.spec,
        "seeds": [seed, seed + episodes - 1],
        "map_pool": map_pool,
        "config": config.replace(end_on_collision=False).to_dict(),
        "summary": summarize(records),
        "episodes": [dict(x.to_dict(), success=x.success) for x in records],
    }


def format_summary(summary: dict[str, Any]) -> str:
    """A few human lines for the terminal."""

    def rate(name: str) -> str:
        v = summary[name]
        return f"{100 * v['rate']:.1f}% [{100 * v['low']:.1f}-{100 * v['high']:.1f}%]"

    def mean(name: str, digits: int = 3) -> str:
        v = summary[name]
        return f"{v['mean']:.{digits}f} [{v['low']:.{digits}f}, {v['high']:.{digits}f}]"

    def optional(name: str, digits: int = 3) -> str:
        return "-" if summary.get(name) is None else mean(name, digits)

    return "\n".join(
        [
            f"episodes:                     {summary['episodes']}",
            f"success (no collision):       {rate('success')}",
            f"reached goal:                 {rate('reached')}",
            f"timeouts:                     {rate('timeout')}",
            f"any collision:                {rate('any_collision')}",
            f"  with walls / pedestrians:   {rate('any_wall_collision')} / {rate('any_pedestrian_collision')}",
            f"wall collisions / episode:    {mean('wall_collisions_per_episode')}",
            f"ped. collisions / episode:    {mean('pedestrian_collisions_per_episode')}",
            f"episode PerfScore:            {mean('perfscore')}",
            f"  goal / wall / ped. terms:   {mean('goal_term')} / {mean('wall_term')} / {mean('pedestrian_term')}",
            f"time to goal [s]:             {optional('time_to_goal', 2)}",
            f"path length [m]:              {mean('path_length', 2)}",
            f"min. clearance, walls [m]:    {optional('min_static_clearance')}",
            f"min. clearance, agents [m]:   {optional('min_dynamic_clearance')}",
            f"time within {NEAR_DISTANCE} m of an agent [s]: {mean('near_time', 2)}",
        ]
    )


