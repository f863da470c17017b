"""The ceiling of a set of episodes: which of them any navigator could solve at all.

`episode_ceilings(config, seeds)` draws the same episodes as `marl_evo.evaluation.rollout.run_seeds`
(episode k of an evaluation with ``--seed S`` is seed S + k), records their pedestrians' future with
the batched core, and solves each with both bounds of `marl_evo.oracle.solve`, refining the grid where
they differ. An episode is *solvable* when the certified search finds a collision-free path (so the
oracle navigator succeeds on it), *unsolvable* when the proven search finds none (no navigator can
succeed), and *undecided* otherwise. `summarize_ceilings` gives the rates with Wilson intervals.

What the ceiling assumes: a holonomic disc of the robot's radius and top speed, perfect foresight of
the pedestrians, and pedestrians that do not react to the robot (scripted walkers; anything else is
refused). A real robot turns at a limited rate and sees only what its sensors show, so the ceiling is
an upper bound on the collision-free success of every navigator on the same episodes.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.oracle.future import PedestrianFuture, record_futures
from marl_evo.oracle.solve import CAUSES, Problem, search
from marl_evo.stats import wilson_interval
from marl_evo.world.scenario import Scenario, build_scenario

DEFAULT_RESOLUTION = 0.05
"""Cell side [m] of the first search."""
DEFAULT_REFINE = 1
"""Halvings of the cell side tried on the episodes whose two bounds differ."""
ORACLE_VERSION = 2
"""Bumped whenever an answer of the oracle could change, so that kept results are not reused."""


@dataclass(frozen=True)
class EpisodeCeiling:
    """The ceiling of one episode (steps count from the episode's start; dt as its config)."""

    seed: int
    solvable: bool | None  # True: certified; False: proven unsolvable; None: undecided
    arrival: int | None  # earliest certified arrival step
    arrival_bound: int | None  # earliest step any navigator could arrive (proven search)
    walls_only: bool | None  # the same question with the walls alone
    cause: str | None  # why it is unsolvable (one of CAUSES), for proven-unsolvable episodes
    resolution: float  # the finest cell side used [m]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeCeiling:
        return cls(**data)


def scenario_problem(scenario: Scenario, future: PedestrianFuture) -> Problem:
    """The oracle's view of an episode."""
    c = scenario.config
    robot = scenario.agents[0]
    m = scenario.map
    return Problem(
        start=np.asarray(robot.position, np.float64), goal=np.asarray(robot.goal, np.float64),
        radius=float(robot.radius), speed=float(robot.v_max), dt=float(c.dt), tolerance=float(c.goal_tolerance),
        max_steps=int(c.max_steps), walls=np.ascontiguousarray(m.walls, np.float64),
        bounds=tuple(m.bounds) if m.walled else None, future=future,
    )


def solve_problem(problem: Problem, seed: int = 0, *, resolution: float = DEFAULT_RESOLUTION,
                  refine: int = DEFAULT_REFINE) -> EpisodeCeiling:
    """Both bounds, refined where they differ; the walls-only answer; the cause of a proven failure."""
    h = float(resolution)
    for level in range(refine + 1):
        cert = search(problem, h, certified=True)
        proof = search(problem, h, certified=False)
        if cert.arrival is not None or proof.arrival is None or level == refine:
            break
        h *= 0.5
    walls_proof = search(problem, h, certified=False, pedestrians=False)
    walls_only: bool | None
    if walls_proof.arrival is None:
        walls_only = False
    else:
        walls_only = True if cert.arrival is not None else (
            search(problem, h, certified=True, pedestrians=False).arrival is not None or None)
    solvable = True if cert.arrival is not None else (False if proof.arrival is None else None)
    cause = None
    if solvable is False:
        boxed_in = proof.extinct and search(problem, h, certified=False, prune=False).extinct
        cause = CAUSES[0] if walls_only is False else (CAUSES[1] if boxed_in else CAUSES[2])
    return EpisodeCeiling(
        seed=int(seed), solvable=solvable, arrival=cert.arrival, arrival_bound=proof.arrival,
        walls_only=walls_only, cause=cause, resolution=h,
    )


def episode_ceilings(
    config: EnvConfig,
    seeds: Sequence[int],
    *,
    map_pool: int | None = None,
    map_indices: Sequence[int] | None = None,
    pedestrian_controller: str | None = None,
    resolution: float = DEFAULT_RESOLUTION,
    refine: int = DEFAULT_REFINE,
    batch: int = 16,
    progress: Any = None,
) -> list[EpisodeCeiling]:
    """The ceiling of the episodes of ``config`` with these seeds (as an evaluation draws them, with
    the same ``map_pool`` or ``map_indices``; ``pedestrian_controller`` drives every pedestrian, as
    ``--pedestrian-policy`` does: a scripted walker name, anything else is refused). ``progress``: an object with ``update(n)`` (e.g. a tqdm
    bar), told of every finished episode."""
    _check(resolution, refine)
    config = config.replace(end_on_collision=False)
    seeds = [int(s) for s in seeds]
    maps = [None] * len(seeds) if map_indices is None else [int(m) for m in map_indices]
    out: list[EpisodeCeiling] = []
    for i in range(0, len(seeds), batch):
        chunk = seeds[i : i + batch]
        scenarios = [build_scenario(config, s, map_pool=map_pool, map_index=m,
                                    pedestrian_controller=pedestrian_controller)
                     for s, m in zip(chunk, maps[i : i + batch])]
        futures = record_futures(scenarios)
        for seed, scenario, future in zip(chunk, scenarios, futures):
            out.append(solve_problem(scenario_problem(scenario, future), seed, resolution=resolution, refine=refine))
            if progress is not None:
                progress.update(1)
    return out


def scenario_ceilings(scenarios: Sequence[Scenario], *, resolution: float = DEFAULT_RESOLUTION,
                      refine: int = DEFAULT_REFINE, batch: int = 16) -> list[EpisodeCeiling]:
    """The ceiling of episodes already drawn (e.g. a suite's, with the robot placed by the suite). Episodes
    whose problems are identical (a static suite's runs of one cell: the same map, start, goal and no
    walker) are solved once."""
    _check(resolution, refine)
    out: list[EpisodeCeiling] = []
    solved: dict[str, EpisodeCeiling] = {}
    for i in range(0, len(scenarios), batch):
        chunk = list(scenarios[i : i + batch])
        for scenario, future in zip(chunk, record_futures(chunk)):
            problem = scenario_problem(scenario, future)
            key = problem_digest(problem)
            if key not in solved:
                solved[key] = solve_problem(problem, scenario.seed, resolution=resolution, refine=refine)
            out.append(replace(solved[key], seed=scenario.seed))
    return out


def problem_digest(problem: Problem) -> str:
    """A hash of everything an episode's answer depends on (equal digests: the same answer)."""
    h = hashlib.sha256()
    for array in (problem.start, problem.goal, problem.walls, problem.future.positions, problem.future.radius):
        a = np.ascontiguousarray(array, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(repr((problem.radius, problem.speed, problem.dt, problem.tolerance, problem.max_steps,
                   problem.bounds)).encode())
    return h.hexdigest()


def _check(resolution: float, refine: int) -> None:
    if not (isinstance(resolution, (int, float)) and 0.005 <= resolution <= 0.5):
        raise ValueError(f"resolution = {resolution!r}: expected a cell side in [0.005, 0.5] m")
    if isinstance(refine, bool) or not isinstance(refine, int) or not 0 <= refine <= 3:
        raise ValueError(f"refine = {refine!r}: expected 0, 1, 2 or 3 halvings of the cell side")


def summarize_ceilings(ceilings: Sequence[EpisodeCeiling]) -> dict[str, Any]:
    """Solvable fractions (certified: the lower bound; proven: one minus the proven-unsolvable
    fraction, the upper bound) with 95% Wilson intervals, walls alone, arrivals and causes."""
    n = len(ceilings)

    def rate(k: int) -> dict[str, float]:
        low, high = wilson_interval(k, n)
        return {"rate": k / n if n else math.nan, "low": low, "high": high, "count": k}

    certified = sum(c.solvable is True for c in ceilings)
    ruled_out = sum(c.solvable is False for c in ceilings)
    arrivals = [c.arrival for c in ceilings if c.arrival is not None]
    return {
        "episodes": n,
        "certified": rate(certified),
        "proven": rate(n - ruled_out),
        "undecided": sum(c.solvable is None for c in ceilings),
        "walls_only": rate(sum(c.walls_only is True for c in ceilings)),
        "arrival_steps": None if not arrivals else {
            "mean": float(np.mean(arrivals)), "median": float(np.median(arrivals)), "max": int(max(arrivals))},
        "causes": {cause: sum(c.cause == cause for c in ceilings) for cause in CAUSES},
    }


def certified_path(problem: Problem, t0: int = 0, *, resolution: float = DEFAULT_RESOLUTION,
                   refine: int = DEFAULT_REFINE) -> tuple[np.ndarray, bool]:
    """The certified path from ``problem.start`` at step ``t0`` (points at steps t0, t0 + 1, ...) and
    whether it arrives, refining the grid as `solve_problem` does; with no arrival, the path to the
    reachable point nearest the goal."""
    h = float(resolution)
    path = None
    for level in range(refine + 1):
        cert = search(problem, h, certified=True, t0=t0, keep_path=True)
        if cert.arrival is not None:
            return cert.path, True
        path = cert.path if path is None or level == 0 else path
        if level == refine or search(problem, h, certified=False, t0=t0).arrival is None:
            break
        h *= 0.5
    return path, False


def against_ceiling(successes: Sequence[bool], ceilings: Sequence[EpisodeCeiling]) -> dict[str, Any]:
    """A success rate read against the ceiling of the same episodes: the success rate as a fraction of
    the certified and of the proven solvable share, the success rate on the certified episodes, and how
    many successes fall on episodes proven unsolvable (0 unless the oracle is wrong)."""
    if len(successes) != len(ceilings):
        raise ValueError(f"{len(successes)} episodes against {len(ceilings)} ceilings")
    n = len(ceilings)
    k = sum(bool(s) for s in successes)
    certified = sum(c.solvable is True for c in ceilings)
    possible = n - sum(c.solvable is False for c in ceilings)
    on_certified = sum(bool(s) for s, c in zip(successes, ceilings) if c.solvable is True)
    return {
        "success": k / n if n else math.nan,
        "ceiling": certified / n if n else math.nan,
        "ceiling_proven": possible / n if n else math.nan,
        "of_ceiling": k / certified if certified else math.nan,
        "of_proven_ceiling": k / possible if possible else math.nan,
        "success_on_solvable": on_certified / certified if certified else math.nan,
        "successes_ruled_out": sum(bool(s) for s, c in zip(successes, ceilings) if c.solvable is False),
    }
