"""``run_study``: train every (method, seed), validate their checkpoints, test the chosen ones, report.

Three stages, each resumable from the output folder:

1. training: each (method, seed) is one task of `marl_evo.executors.run_chunks` (in this process, a
   local process pool, or Ray): ``marl-evo train`` of the study's training config with the method's
   curriculum, the seed and the step budget, into ``OUT/runs/METHOD/seedS``. A killed run resumes from
   its newest checkpoint (same weights as an uninterrupted one); finished runs are in ``train.jsonl``.
2. validation: the checkpoints nearest every ``validate_every`` environment steps (training plus
   scoring steps) and the last one, on the validation set; each run keeps its best (ties: the later).
3. test: the kept checkpoints and the baselines on the three held-out test sets.

Evaluation chunks are one (policy, config) each, saved in ``validation.jsonl`` / ``test.jsonl`` as
they finish; their keys name the checkpoint file, so a study grown by a method or a seed reuses what
is there. Every figure is computed from these files by `marl_evo.study.report`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from marl_evo.config import load_toml
from marl_evo.curriculum.log import LOG_NAME, read_log
from marl_evo.curriculum.scorer import score_chunk
from marl_evo.executors import ChunkStore, fingerprint, run_chunks
from marl_evo.oracle.store import kept_ceilings
from marl_evo.policies import load
from marl_evo.policies.registry import split_navigator
from marl_evo.study.config import Method, StudyConfig, merge_tables
from marl_evo.study.report import build_report, write_report
from marl_evo.study.sets import EvalSet, evaluation_sets
from marl_evo.training import checkpoints, train
from marl_evo.training.curriculum import training_steps

__all__ = ["checkpoint_steps", "run_study", "training_config", "validation_checkpoints"]

WALL_FILE = "wall_time.json"


# ------------------------------------------------------------------------------------ training
def _absolute(base: Path, value: str) -> str:
    p = Path(value).expanduser()
    return str(p if p.is_absolute() else (base / p).resolve())


def training_config(study: StudyConfig, method: Method, seed: int) -> dict[str, Any]:
    """The training config of one (method, seed): the study's training file with its overrides, the
    method's curriculum, the seed and the budget (iterations enough to reach it; the budget ends it)."""
    here = study.training.parent
    raw = merge_tables(load_toml(study.training), study.overrides)
    env = dict(raw.get("env", {}))
    if "file" in env:
        env["file"] = _absolute(here, env["file"])
    raw["env"] = env
    for table in ("actor", "critic"):
        if isinstance(raw.get(table), Mapping) and "checkpoint" in raw[table]:
            raw[table] = dict(raw[table], checkpoint=_absolute(here, raw[table]["checkpoint"]))
    raw["seed"] = int(seed)
    raw["curriculum"] = str(method.curriculum)
    raw["total_steps"] = int(study.total_steps)
    per_iteration = int(raw["num_envs"]) * int(raw["runner"]["num_steps_per_env"])
    raw["iterations"] = math.ceil(study.total_steps / per_iteration)
    if method.goal != "goal":
        raw["goal"] = method.goal
    return raw


def run_dir(out: Path, method: str, seed: int) -> Path:
    return out / "runs" / method / f"seed{seed}"


def train_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One (method, seed) training (in any process); resumes a killed run. Returns its step counts and
    wall time (summed over resumed parts)."""
    folder = Path(task["folder"])
    t0 = time.perf_counter()
    train(task["config"], folder.parent, name=folder.name, quiet=True, evaluate=False)
    wall = folder / WALL_FILE
    parts = json.loads(wall.read_text()) if wall.exists() else []
    parts.append(time.perf_counter() - t0)
    wall.write_text(json.dumps(parts))
    its = _checkpoint_iterations(folder)
    done = its[-1] + 1 if its else 0  # model_IT.pt holds IT + 1 completed iterations
    steps = training_steps(task["config"], done)
    return {"iterations": done, "training_steps": steps, "scoring_steps": _scoring_steps(folder, steps),
            "wall_s": float(sum(parts))}


def _checkpoint_iterations(folder: Path) -> list[int]:
    return [it for it, _ in checkpoints(folder)]


def _scoring_steps(folder: Path, step: int) -> int:
    """The curriculum's scoring steps up to training step ``step``: those of its log's last update made at
    or before it. A record's ``step`` counts training *and* the scoring before that update (the record's
    own ``scoring_steps`` include the update's), so its training step is ``step`` less the scoring steps
    of the record before it."""
    path = folder / LOG_NAME
    if not path.exists():
        return 0
    best = before = 0
    for record in read_log(path):
        if int(record.get("step", 0)) - before <= step:
            best = int(record.get("scoring_steps", 0))
        before = int(record.get("scoring_steps", 0))
    return best


def checkpoint_steps(folder: Path, config: Mapping[str, Any]) -> list[tuple[int, int, Path]]:
    """(iteration, environment steps including scoring, path) of every checkpoint of a run (``model_IT.pt``
    holds IT + 1 completed iterations)."""
    out = []
    for it, path in checkpoints(folder):
        steps = training_steps(config, it + 1)
        out.append((it, steps + _scoring_steps(folder, steps), path))
    return out


def validation_checkpoints(points: Sequence[tuple[int, int, Path]], every: int) -> list[tuple[int, int, Path]]:
    """The first checkpoint at or past every multiple of ``every`` environment steps, and the last."""
    if not points:
        return []
    chosen, k = [], 1
    for point in points:
        if point[1] >= k * every:
            chosen.append(point)
            while k * every <= point[1]:
                k += 1
    if chosen[-1] is not points[-1]:
        chosen.append(points[-1])
    return chosen


# ------------------------------------------------------------------------------------ evaluation
def _policy_spec(mode: str, path: Path | str) -> str:
    return ("wp+" if mode == "wp+" else "") + str(path)


def _set_settings(s: EvalSet) -> dict[str, Any]:
    return {"name": s.name, "configs": [[k, c.to_dict()] for k, c in s.configs], "seeds": list(s.seeds)}


def evaluate(policies: Mapping[str, str], sets: Sequence[EvalSet], store_path: Path, *, num_envs: int,
             executor: str, workers: int | None, address: str | None, progress: bool, desc: str
             ) -> dict[str, dict[str, dict[str, list[dict[str, Any]]]]]:
    """``{policy key: {set: {config key: [episode record dicts]}}}``: every policy on every config of
    every set (``policies``: key -> spec), one chunk per (policy, config), saved to ``store_path``."""
    tasks, weights = {}, {}
    for pkey, spec in policies.items():
        for s in sets:
            for ckey, config in s.configs:
                key = f"{pkey}|{s.name}|{ckey}"
                tasks[key] = {"config": config.to_dict(), "policy": {"spec": spec}, "seeds": list(s.seeds),
                              "num_envs": min(num_envs, len(s.seeds)), "map_pool": None, "end_on_collision": False}
                weights[key] = len(s.seeds)
    store = ChunkStore(store_path, fingerprint({"sets": [_set_settings(s) for s in sets], "num_envs": num_envs}))
    results = run_chunks(score_chunk, tasks, executor=executor, workers=workers, address=address, store=store,
                         weights=weights, progress=progress, desc=desc, unit="episode")
    out: dict[str, dict[str, dict[str, list[dict[str, Any]]]]] = {}
    for key, records in results.items():
        pkey, sname, ckey = key.split("|")
        out.setdefault(pkey, {}).setdefault(sname, {})[ckey] = records
    return out


def success_of(records_by_config: Mapping[str, Sequence[Mapping[str, Any]]]) -> float:
    """Mean collision-free success over every episode of a set."""
    flags = [bool(r["reached"]) and r["wall_collisions"] + r["pedestrian_collisions"] == 0
             for recs in records_by_config.values() for r in recs]
    return sum(flags) / len(flags) if flags else math.nan


# ------------------------------------------------------------------------------------ the study
def _resolve_spec(study: StudyConfig, spec: str) -> str:
    """A baseline spec with a relative path made relative to the study file (if that path exists)."""
    prefix, rest = split_navigator(spec)
    head, sep, path = rest.partition(":") if rest.startswith("ga3c-cadrl:") else ("", "", rest)
    candidate = Path(study.source).parent / path
    if ("/" in path or path.endswith(".pt")) and not Path(path).is_absolute() and (
            candidate.exists() or candidate.with_suffix(".index").exists() or Path(str(candidate) + ".index").exists()):
        path = str(candidate.resolve())
    return prefix + head + sep + path


def _check_baselines(study: StudyConfig, baselines: Mapping[str, str]) -> None:
    """Every baseline loads now, not after hours of training (a missing file is named)."""
    import warnings

    for label, spec in baselines.items():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                load(spec)
        except Exception as e:  # any failure to load is the config's error, reported with its name
            raise ValueError(f"{study.source}: baselines: {label.removeprefix('baseline:')!r} does not load: {e}") from e


def run_study(study: StudyConfig, out: str | Path, *, executor: str = "local", workers: int | None = None,
              address: str | None = None, quiet: bool = False, stream: Any = None) -> dict[str, Any]:
    """Run (or resume) the study into ``out``; returns the report's data (also written there)."""
    import sys

    stream = stream or sys.stdout
    baselines = {f"baseline:{b}": _resolve_spec(study, b) for b in study.baselines}
    _check_baselines(study, baselines)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = (lambda msg: None) if quiet else (lambda msg: print(msg, file=stream, flush=True))

    runs = {}
    for m in study.methods:
        for seed in study.seeds:
            runs[f"{m.name}/seed{seed}"] = {"config": training_config(study, m, seed),
                                            "folder": str(run_dir(out, m.name, seed).resolve())}
    say(f"study {study.name}: {len(study.methods)} method(s) x {len(study.seeds)} seed(s), "
        f"{study.total_steps:,} environment steps each -> {out}")
    # the runs' own folders refuse a changed config; the store only says which runs finished, so a study
    # grown by a method or a seed keeps the runs it has
    store = ChunkStore(out / "train.jsonl", fingerprint({"training": str(study.training), "total_steps": study.total_steps,
                                                         "overrides": dict(study.overrides)}))
    trained = _train_all(runs, store, executor, workers, address, not quiet)

    validation, tests = evaluation_sets(study)
    candidates: dict[str, list[tuple[int, int, Path]]] = {}
    policies: dict[str, str] = {}
    paths: dict[str, Path] = {}
    for key, task in runs.items():
        points = validation_checkpoints(checkpoint_steps(Path(task["folder"]), task["config"]), study.validate_every)
        candidates[key] = points
        method = study.method(key.split("/")[0])
        for it, _steps, path in points:
            paths[f"{key}@{it}"] = path
            policies[f"{key}@{it}"] = _policy_spec(method.modes[0], path)
    say(f"validation: {len(policies)} checkpoint(s) x {validation.episodes} episodes")
    val = evaluate(policies, [validation], out / "validation.jsonl", num_envs=study.eval_num_envs, executor=executor,
                   workers=workers, address=address, progress=not quiet, desc="validation")

    chosen: dict[str, str] = {}
    for key, points in candidates.items():
        best = max(points, key=lambda p: (success_of(val[f"{key}@{p[0]}"]["validation"]), p[0]))
        chosen[key] = f"{key}@{best[0]}"
    test_policies = {}
    for key, c in chosen.items():
        method = study.method(key.split("/")[0])
        for mode in method.modes:
            test_policies[method.test_key(c, mode)] = _policy_spec(mode, paths[c])
    test_policies.update(baselines)
    say(f"test: {len(test_policies)} polic(ies) x {sum(s.episodes for s in tests)} episodes")
    test = evaluate(test_policies, tests, out / "test.jsonl", num_envs=study.eval_num_envs, executor=executor,
                    workers=workers, address=address, progress=not quiet, desc="test")

    ceilings = test_ceilings(tests, out / "ceiling", say)
    data = build_report(study, runs, trained, candidates, val, chosen, test, baselines, validation, tests, ceilings)
    paths = write_report(data, out)
    say("wrote " + ", ".join(str(p) for p in paths.values()))
    return data


def test_ceilings(sets: Sequence[EvalSet], cache: Path, say: Any = None) -> dict[str, dict[str, list]]:
    """The ceiling of every episode of the test sets (`marl_evo.oracle`), kept in ``cache``."""
    if say is not None:
        say(f"ceiling: {sum(s.episodes for s in sets)} test episodes")
    return {s.name: {name: kept_ceilings(config, list(s.seeds), cache_dir=cache) for name, config in s.configs}
            for s in sets}


def _train_all(runs: Mapping[str, Mapping[str, Any]], store: ChunkStore, executor: str, workers: int | None,
               address: str | None, progress: bool) -> dict[str, Any]:
    tasks = dict(runs)
    return run_chunks(train_task, tasks, executor=executor, workers=workers, address=address, store=store,
                      retries=2, progress=progress, desc="training runs", unit="run")
