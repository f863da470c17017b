"""The paper's experiment suites (static, dynamic, complex) as data, run for any policy specs.

A suite file (``envs/suites/NAME.toml``) names a metric, the runs per cell, a seed, a ``[base]`` of
`EnvConfig` fields, and ``[[cells]]``, each with its config fields and the paper's figures. How a run
starts (``start``):

* ``"longest"``: the robot travels the longest shortest path of the cell's map (cached map 0 of its
  config), one map and path per cell, each run with its own episode seed; the path keeps the robot's
  radius + ``start_clearance`` (at least `_PATH_CLEARANCE`) from the walls, so that its ends, which lie
  in room corners, do too;
* ``"config"``: every run draws its episode from its seed, as any evaluation does;
* ``"fixed"``: ``goals`` fixed start-goal pairs per map (drawn once from the suite seed), each run
  with its own pedestrians; pedestrians that would start on the robot's fixed start are left out, and
  the config's hidden walkers (`EnvConfig.hidden_pedestrians`) are drawn for the fixed route.

Where a path cannot be walked in the suite's time limit at the robot's speed, the limit becomes
``time_factor`` x path length / speed (reported per cell). Collisions are events (entering contact with
a wall or another agent), counted and going on, as in every evaluation; close calls are entering
within the PerfScore distance (0.3 m) of another agent, the paper's "too close" count.

With a `ChunkStore`, every finished (cell, goal, policy) is saved as it completes (its runs, summary and
example run) and found there again by a later run with the same suite, run count and batch size: an
interrupted experiment resumes, and a policy added to an experiment runs alone while the others' results
are read back. A policy is known by its spec and the bytes of the files it names, so a retrained
checkpoint runs again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.evaluation.rollout import NEAR_DISTANCE, wilson_interval
from marl_evo.executors import ChunkStore, fingerprint
from marl_evo.fields import check_choice, check_int, check_keys
from marl_evo.oracle.ceiling import ORACLE_VERSION, scenario_ceilings, summarize_ceilings
from marl_evo.policies.registry import GA3C_PREFIX, RobotPolicy, behaviour_version, load, split_navigator
from marl_evo.render.episode import EpisodeRecorder
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.scenario import Scenario, build_scenario, cached_map, draw_start_goal
from marl_evo.world.state import ROBOT
from marl_evo.world.stepping_out import hidden_stream, hide_walkers

__all__ = ["SUITE_NAMES", "Suite", "SuiteCell", "load_suite", "run_suite", "suite_fingerprint", "suite_path"]

SUITE_NAMES = ("static", "dynamic", "complex")
_STARTS = ("longest", "config", "fixed")
_METRICS = ("success", "collisions")
_SUITE_KEYS = {"name", "metric", "runs", "seed", "start", "goals", "time_limit", "time_factor", "paper_methods",
               "paper_runs", "base", "cells"}
_CELL_KEYS = {"name", "config", "paper", "paper_collisions"}
_PATH_CLEARANCE = 0.1
"""Extra clearance [m] over the robot's radius of the paths the suites send the robot along."""


@dataclass(frozen=True)
class SuiteCell:
    """One row of a suite's table: a config and the paper's figures for it (per goal where there are goals)."""

    name: str
    config: EnvConfig
    paper: tuple[Any, ...] = ()
    paper_collisions: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Suite:
    """A suite file, validated (see the module docstring)."""

    name: str
    metric: str
    runs: int
    seed: int
    start: str
    cells: tuple[SuiteCell, ...]
    goals: int = 1
    time_limit: float = 30.0
    time_factor: float = 1.5
    paper_methods: tuple[str, ...] = ()
    paper_runs: int = 10


def suite_path(name: str) -> Path:
    """The file of a named suite (``envs/suites/NAME.toml`` beside the package), or ``name`` as a path."""
    if name in SUITE_NAMES:
        return Path(__file__).resolve().parents[2] / "envs" / "suites" / f"{name}.toml"
    return Path(name)


def load_suite(name_or_path: str | Path) -> Suite:
    """A suite by name (static, dynamic, complex) or TOML path; unknown keys and bad values raise ValueError."""
    path = suite_path(str(name_or_path))
    if not path.is_file():
        raise ValueError(f"suite {str(name_or_path)!r}: no such file {str(path)!r}; expected one of {SUITE_NAMES} or a TOML path")
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    where = f"suite {path.name}"
    check_keys(where, data, _SUITE_KEYS)
    metric = check_choice(where, "metric", data.get("metric", "success"), _METRICS, sep=": ")
    start = check_choice(where, "start", data.get("start", "config"), _STARTS, sep=": ")
    for key in ("runs", "goals", "paper_runs"):
        check_int(where, key, data.get(key, 1), 1, sep=": ")
    base = dict(data.get("base", {}))
    cells = []
    for raw in data.get("cells", []):
        check_keys(f"{where}: cell {raw.get('name')!r}", raw, _CELL_KEYS)
        fields = {**base, **raw.get("config", {})}
        try:
            config = EnvConfig(**fields)
        except TypeError as exc:
            raise ValueError(f"suite {path.name}: cell {raw.get('name')!r}: {exc}") from None
        cells.append(SuiteCell(str(raw["name"]), config, tuple(raw.get("paper", ())), tuple(raw.get("paper_collisions", ()))))
    if not cells:
        raise ValueError(f"suite {path.name}: no [[cells]]")
    return Suite(
        name=str(data.get("name", path.stem)), metric=metric, runs=int(data.get("runs", 100)),
        seed=int(data.get("seed", 0)), start=start, cells=tuple(cells), goals=int(data.get("goals", 1)),
        time_limit=float(data.get("time_limit", 30.0)), time_factor=float(data.get("time_factor", 1.5)),
        paper_methods=tuple(data.get("paper_methods", ())), paper_runs=int(data.get("paper_runs", 10)),
    )


# ------------------------------------------------------------------------------------------ episodes
@dataclass(frozen=True)
class _Task:
    """Runs of one (cell, goal): their config and scenarios."""

    cell: SuiteCell
    goal: int
    config: EnvConfig
    scenarios: tuple[Scenario, ...]
    path_length: float | None
    dropped: int  # pedestrians left out where they would start on the robot's fixed start


def _limit(suite: Suite, config: EnvConfig, length: float) -> EnvConfig:
    need = suite.time_factor * length / config.robot_speed
    return config.replace(time_limit=float(math.ceil(need)) if need > suite.time_limit else suite.time_limit,
                          end_on_collision=False)


def _with_robot(scenario: Scenario, start: np.ndarray, goal: np.ndarray) -> tuple[Scenario, int]:
    """The scenario with the robot moved to ``start`` and ``goal`` (its hidden walkers, drawn for that
    route) and without the pedestrians that would start on it; how many were left out."""
    robot = dataclasses.replace(scenario.agents[ROBOT], position=np.asarray(start, float), goal=np.asarray(goal, float))
    pedestrians = list(scenario.agents[1:])
    if scenario.config.hidden_pedestrians:
        pedestrians = hide_walkers(scenario.map, scenario.config, robot, pedestrians, hidden_stream(scenario.seed))
    gap = scenario.config.start_clearance
    keep = [a for a in pedestrians
            if np.hypot(*(a.position - robot.position)) >= a.radius + robot.radius + gap]
    return dataclasses.replace(scenario, agents=(robot, *keep)), len(scenario.agents) - 1 - len(keep)


def _tasks(suite: Suite, runs: int, cells: Sequence[SuiteCell]) -> list[_Task]:
    tasks = []
    seeds = range(suite.seed, suite.seed + runs)
    for ci, cell in enumerate(cells):
        base = cell.config.replace(end_on_collision=False, time_limit=suite.time_limit)
        if suite.start == "config":
            tasks.append(_Task(cell, 0, base, tuple(build_scenario(base, s) for s in seeds), None, 0))
            continue
        world = cached_map(base, 0)
        clearance = base.robot_radius + _PATH_CLEARANCE
        if suite.start == "longest":  # its ends keep the start clearance from the walls (they lie in corners)
            pairs = [world.longest_shortest_path(base.robot_radius + max(_PATH_CLEARANCE, base.start_clearance))]
        else:
            rng = np.random.default_rng([suite.seed, ci])
            pairs = []
            for _ in range(suite.goals):
                a, b = draw_start_goal(world, base, rng)
                pairs.append((a, b, world.shortest_path_length(a, b, clearance)))
        for k, (a, b, length) in enumerate(pairs):
            config = _limit(suite, base, length)
            built, dropped = [], 0
            for s in seeds:
                scenario, gone = _with_robot(build_scenario(config, s, map_index=0, hide=False), a, b)
                built.append(scenario)
                dropped += gone
            tasks.append(_Task(cell, k, config, tuple(built), float(length), dropped))
    return tasks


def _run(policy: RobotPolicy, config: EnvConfig, scenarios: Sequence[Scenario], num_envs: int,
         record: int | None = None, gif_size: int | None = None) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """Run the scenarios (batched ``num_envs`` at a time); per-run outcomes, and the trajectory of run
    ``record`` (robot and pedestrian positions, the navigator's waypoints where it has them), with
    ``gif_size`` also an `EpisodeRecorder` of it (frames of that many pixels, waypoints and global plan
    included) under ``"recorder"``."""
    ctrl = policy.as_controller()
    e = min(num_envs, len(scenarios))
    sim = CrowdSimulation(config, e, controllers={policy.controller_key: ctrl}, robot_controller=policy.controller_key)
    slot = np.arange(e)
    sim.reset([scenarios[i].seed for i in range(e)], None, scenarios=list(scenarios[:e]))
    upcoming = e
    running = np.ones(e, bool)
    walls, peds, close = (np.zeros(e, np.int64) for _ in range(3))
    near_before = sim.state.pair_clearance[:, ROBOT].min(axis=1) <= NEAR_DISTANCE
    out: dict[int, dict[str, Any]] = {}
    trace: dict[str, list] | None = {"robot": [], "others": [], "waypoints": []} if record is not None else None

    def log(env: int) -> None:
        s = sim.state
        trace["robot"].append(s.pos[env, ROBOT].copy())
        trace["others"].append(s.pos[env, 1 : int(s.present[env].sum())].copy())
        wp = getattr(ctrl, "waypoints", None)
        trace["waypoints"].append(None if wp is None else wp[env, ROBOT].copy())

    recorder = None
    if trace is not None and record < e:
        log(int(np.flatnonzero(slot == record)[0]))
        if gif_size is not None:
            recorder = EpisodeRecorder(sim, env=int(np.flatnonzero(slot == record)[0]), size=gif_size)

    def frame(env: int) -> None:
        wp = getattr(ctrl, "waypoints", None)
        planner = getattr(ctrl, "planner", None)
        recorder.record(waypoint=None if wp is None else wp[env, ROBOT],
                        plan=None if planner is None else planner.plan_of(env, ROBOT))

    while running.any():
        result = sim.step()
        near = result.dynamic_clearance[:, ROBOT] <= NEAR_DISTANCE
        walls += result.wall_collision[:, ROBOT] & running
        peds += result.pedestrian_collision[:, ROBOT] & running
        close += near & ~near_before & running
        near_before = near
        if trace is not None and (slot == record).any() and running[slot == record].all():
            log(int(np.flatnonzero(slot == record)[0]))
            if recorder is not None and recorder.env == int(np.flatnonzero(slot == record)[0]):
                frame(recorder.env)
        finished = np.flatnonzero(result.done[:, ROBOT] & running)
        for env in finished:
            item = int(slot[env])
            out[item] = {
                "seed": scenarios[item].seed, "reached": bool(sim.reached_ever[env, ROBOT]),
                "steps": int(sim.state.step_count[env]), "wall_collisions": int(walls[env]),
                "pedestrian_collisions": int(peds[env]), "close_calls": int(close[env]),
            }
            out[item]["success"] = bool(out[item]["reached"] and walls[env] + peds[env] == 0)
        fresh = finished[: max(0, len(scenarios) - upcoming)]
        running[finished[len(fresh):]] = False
        if len(fresh):
            slot[fresh] = np.arange(upcoming, upcoming + len(fresh))
            upcoming += len(fresh)
            sim.reset([scenarios[i].seed for i in slot[fresh]], fresh, scenarios=[scenarios[i] for i in slot[fresh]])
            walls[fresh] = peds[fresh] = close[fresh] = 0
            near_before[fresh] = sim.state.pair_clearance[fresh, ROBOT].min(axis=1) <= NEAR_DISTANCE
            if trace is not None and record in slot[fresh].tolist():
                log(int(np.flatnonzero(slot == record)[0]))
    example = None
    if trace is not None:
        s = scenarios[record]
        example = {"walls": s.map.walls.copy(), "start": s.agents[ROBOT].position, "goal": s.agents[ROBOT].goal,
                   "robot": np.array(trace["robot"]), "others": trace["others"],
                   "waypoints": [w for w in trace["waypoints"] if w is not None], "recorder": recorder}
    return [out[i] for i in range(len(scenarios))], example


def _summary(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(runs)
    k = sum(r["success"] for r in runs)
    low, high = wilson_interval(k, n)
    collisions = [r["wall_collisions"] + r["pedestrian_collisions"] for r in runs]
    return {
        "runs": n,
        "success": {"rate": k / n, "low": low, "high": high, "count": k},
        "reached": sum(r["reached"] for r in runs) / n,
        "collisions_total": int(sum(collisions)),
        "collisions_per_run": float(np.mean(collisions)),
        "close_calls_total": int(sum(r["close_calls"] for r in runs)),
    }


def suite_fingerprint(suite: Suite, *, quick: bool = False, num_envs: int = 16) -> str:
    """What a suite's stored results were computed for: every field of the suite (its cells' configs
    included), quick or full, and the batch size."""
    return fingerprint({"format": _RESULT_FORMAT, "suite": repr(suite), "quick": bool(quick), "num_envs": int(num_envs)})


_RESULT_FORMAT = 1


def _spec_digest(spec: str) -> str:
    """A hash of the files a policy spec names (a checkpoint, a network prefix's files, a run folder's
    files by name, size and time); empty for scripted policies."""
    name = split_navigator(spec)[1]
    path = Path(name[len(GA3C_PREFIX):] if name.startswith(GA3C_PREFIX) else name)
    h = hashlib.sha256()
    if path.is_file():
        h.update(path.read_bytes())
    elif path.is_dir():
        for f in sorted(q for q in path.rglob("*") if q.is_file()):
            st = f.stat()
            h.update(f"{f.relative_to(path)}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    else:
        files = sorted(q for q in path.parent.glob(path.name + ".*") if q.is_file()) if path.name else []
        if not files:
            version = behaviour_version(spec)
            return "" if version == 1 else f"v{version}"  # a scripted planner: its version, not files
        for f in files:
            h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()[:16]


def _example_to_json(example: Mapping[str, Any]) -> dict[str, Any]:
    return {"walls": np.asarray(example["walls"]).tolist(), "start": np.asarray(example["start"]).tolist(),
            "goal": np.asarray(example["goal"]).tolist(), "robot": np.asarray(example["robot"]).tolist(),
            "others": [np.asarray(o).tolist() for o in example["others"]],
            "waypoints": [np.asarray(w).tolist() for w in example["waypoints"]]}


def _example_from_json(data: Mapping[str, Any]) -> dict[str, Any]:
    return {"walls": np.asarray(data["walls"], float).reshape(-1, 4), "start": np.asarray(data["start"], float),
            "goal": np.asarray(data["goal"], float), "robot": np.asarray(data["robot"], float).reshape(-1, 2),
            "others": [np.asarray(o, float).reshape(-1, 2) for o in data["others"]],
            "waypoints": [np.asarray(w, float) for w in data["waypoints"]], "recorder": None}


def _task_ceiling(task: _Task, done: Mapping[str, Any], store: ChunkStore | None) -> dict[str, Any]:
    """The ceiling of a task's runs (kept in the store like a policy's results): its summary and every
    run's ``solvable``."""
    key = f"{task.cell.name}|goal {task.goal}|ceiling|oracle {ORACLE_VERSION}"
    if key in done:
        return done[key]
    ceilings = scenario_ceilings(task.scenarios)
    result = {"summary": summarize_ceilings(ceilings), "solvable": [c.solvable for c in ceilings]}
    if store is not None:
        store.save(key, result)
    return result


def run_suite(
    suite: Suite, policies: Sequence[str], *, quick: bool = False, num_envs: int = 16,
    progress: Callable[[str], None] | None = None, gif_spec: str | None = None, gif_size: int = 360,
    store: ChunkStore | None = None, fresh: bool = False,
) -> dict[str, Any]:
    """Every policy spec on every cell (and goal) of the suite: per-cell summaries, per-run outcomes and
    one example run per cell for each policy, and each policy's wall time per cell. ``quick``: 2 runs of the first cell only (a smoke run).
    ``gif_spec``: that policy's example runs also keep an `EpisodeRecorder` (``example["recorder"]``; it
    is always run, not read back). ``store``: finished (cell, goal, policy) results are saved there
    and those already there are read back (see the module docstring; its fingerprint should be
    `suite_fingerprint` of the same arguments); ``fresh``: forget what the store holds first (once the
    specs have loaded, so that a mistyped spec keeps the old results)."""
    runs = 2 if quick else suite.runs
    cells = suite.cells[:1] if quick else suite.cells
    specs = list(policies)
    if not specs:
        raise ValueError("run_suite: no policy specs")
    loaded = {spec: load(spec, cells[0].config) for spec in specs}  # bad specs fail before any work
    digests = {spec: _spec_digest(spec) for spec in specs}
    if fresh and store is not None and store.path.exists():
        store.path.unlink()
    done = store.load() if store is not None else {}
    tasks = _tasks(suite, runs, cells)
    rows = []
    for task in tasks:
        row = {"cell": task.cell.name, "goal": task.goal, "time_limit": task.config.time_limit,
               "path_length": task.path_length, "pedestrians_left_out": task.dropped, "policies": {}}
        row["ceiling"] = _task_ceiling(task, done, store)
        for spec in specs:
            key = f"{task.cell.name}|goal {task.goal}|{spec}|{digests[spec]}"
            saved = done.get(key) if spec != gif_spec else None
            if saved is not None:
                row["policies"][spec] = {"summary": saved["summary"], "runs": saved["runs"],
                                         "wall_time_s": saved["wall_time_s"],
                                         "example": _example_from_json(saved["example"])}
            else:
                t0 = time.perf_counter()
                outcomes, example = _run(loaded[spec], task.config, task.scenarios, num_envs, record=0,
                                         gif_size=gif_size if spec == gif_spec else None)
                wall = round(time.perf_counter() - t0, 2)
                row["policies"][spec] = {"summary": _summary(outcomes), "runs": outcomes, "wall_time_s": wall,
                                         "example": example}
                if store is not None:
                    store.save(key, {"summary": row["policies"][spec]["summary"], "runs": outcomes,
                                     "wall_time_s": wall, "example": _example_to_json(example)})
            if progress is not None:
                s = row["policies"][spec]["summary"]
                goal = f" goal {task.goal + 1}" if suite.start == "fixed" else ""
                progress(f"{suite.name}: {task.cell.name}{goal}: {spec}: success {s['success']['rate']:.0%}, "
                         f"collisions {s['collisions_total']}" + (" (saved earlier)" if saved is not None else ""))
        paper = task.cell.paper[task.goal] if suite.goals > 1 and task.cell.paper else task.cell.paper
        paper_c = task.cell.paper_collisions[task.goal] if task.cell.paper_collisions else ()
        row["paper"] = list(paper) if isinstance(paper, (list, tuple)) else paper
        row["paper_collisions"] = list(paper_c)
        rows.append(row)
    return {"suite": suite.name, "metric": suite.metric, "runs": runs, "seed": suite.seed, "start": suite.start,
            "quick": quick, "policies": specs, "paper_methods": list(suite.paper_methods),
            "paper_runs": suite.paper_runs, "rows": rows}
