"""``marl-evo demo``: the main job on the built-in defaults, a small sensitivity ranking, a small matrix
and a short curriculum training run.

The ranking evaluates the published GA3C-CADRL when its checkpoint is given or found (``--ga3c``, or
``../shared/ga3c_cadrl`` next to the working directory), else a shipped policy, else the classical
MPC controller; the matrix puts straight, the classical MPC, GA3C-CADRL and the shipped policies
against every pedestrian controller. Then a short run of ``policies/curriculum_population.toml`` (its
learner and env unchanged; a budget of minutes, a smaller population with a generation every few
iterations so that several generations happen) trains into ``OUT/curriculum/`` with its
``curriculum.png``. A few minutes on two cores; rerunning resumes (the training from its checkpoints).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import time
from pathlib import Path
from typing import Any

from marl_evo.commands.common import (
    add_executor_arguments,
    check_executor_arguments,
    shipped_policies,
)
from marl_evo.config import load_toml, paper_ranges
from marl_evo.curriculum.log import read_log
from marl_evo.curriculum.registry import curriculum_class
from marl_evo.shared_files import GA3C_WHERE, find_ga3c

SIZES = {
    "default": {"maps": 20, "episodes": 200, "sweep": 5, "matrix_episodes": 50},
    "quick": {"maps": 2, "episodes": 4, "sweep": 0, "matrix_episodes": 4},
}

ROOT = Path(__file__).resolve().parents[2]
CURRICULUM_RUN = ROOT / "policies" / "curriculum_population.toml"
# The short curriculum run: changes to the shipped training config (top level and [runner]) and to its
# population (curricula/population.toml). Default: 196,608 environment steps, scoring included (at most
# 96 iterations of 64 envs x 32 steps; 1.1-1.8 s each on a free core), a generation of 8 members every
# 8 iterations (11 generations in the README's run); quick: 2 tiny iterations, a generation after each.
CURRICULUM_SIZES: dict[str, dict[str, dict[str, Any]]] = {
    "default": {"run": {"iterations": 96, "total_steps": 196_608}, "runner": {"save_interval": 16},
                "population": {"size": 8, "generation_every": 8}},
    "quick": {"run": {"iterations": 2, "total_steps": 2 * 8 * 8, "num_envs": 8},
              "runner": {"num_steps_per_env": 8, "save_interval": 1},
              "population": {"size": 4, "generation_every": 1, "min_episodes": 0}},
}


def curriculum_demo_config(out_dir: Path, quick: bool = False, source: Path = CURRICULUM_RUN) -> dict[str, Any]:
    """The shipped population-curriculum training config with the demo's budget (`CURRICULUM_SIZES`).

    Its curriculum, with the demo's population options and absolute file paths, is written to
    ``out_dir/population.toml`` (a training config names its curriculum by path)."""
    import tomli_w

    size = CURRICULUM_SIZES["quick" if quick else "default"]
    config = load_toml(source)
    config.update(size["run"])
    config["runner"] = {**config.get("runner", {}), **size["runner"]}
    shipped = (source.parent / config["curriculum"]).resolve()
    curriculum = load_toml(shipped)
    options = curriculum_class(curriculum["name"]).Options
    for key in ("ranges", *getattr(options, "FILE_FIELDS", ())):  # relative paths: from the shipped file
        value = curriculum.get(key)
        if isinstance(value, str) and value not in getattr(options, "FILE_WORDS", ()):
            curriculum[key] = str((shipped.parent / value).resolve())
    curriculum.update(size["population"])
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "population.toml"
    path.write_text(tomli_w.dumps(curriculum), encoding="utf-8")
    config["curriculum"] = str(path.resolve())
    return config


def population_line(record: dict[str, Any]) -> str:
    """One line of a population record of ``curriculum.jsonl``: generation, steps, mean levels."""
    levels = ", ".join(f"{name} {value:.2f}" for name, value in (record.get("levels") or {}).items())
    members = len(record.get("population") or [])
    return (f"generation {record.get('generation', 0)} at {record['step']:,} environment steps "
            f"({record.get('scoring_steps', 0):,} scoring), {members} members, mean levels "
            f"(0 easiest, 1 hardest): {levels}")


def cmd_demo(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.matrix import run_matrix
    from marl_evo.evaluation.matrix import write_report as write_matrix
    from marl_evo.evaluation.plan import EvalPoint, Protocol, check_points
    from marl_evo.evaluation.sensitivity import run_sensitivity, to_markdown
    from marl_evo.evaluation.sensitivity import write_report as write_sensitivity

    check_executor_arguments(args)
    size = SIZES["quick" if args.quick else "default"]
    ga3c = None if args.no_ga3c else find_ga3c(args.ga3c)
    shipped = [] if args.quick else shipped_policies()
    ranges = paper_ranges()
    moderate = ranges.moderate()
    main = ga3c or (shipped[0] if shipped else ("straight" if args.quick else "mpc"))
    robots = ["straight", "mpc", *([ga3c] if ga3c else []), *shipped]
    pedestrians = ["static", "linear", "circle", "random_walk", "social_force", *([ga3c] if ga3c else []), "mix"]
    check_points([EvalPoint(f"{i}", moderate, spec) for i, spec in enumerate(robots)])  # fail before any work
    out = Path(args.out)
    print(f"marl-evo demo -> {out}/")
    print(f"  sensitivity of {main}: 7 variables, {size['maps']} maps x {size['episodes']} episodes per point")
    print(f"  matrix: {', '.join(robots)} x {', '.join(pedestrians)}, {size['matrix_episodes']} episodes per cell")
    course = CURRICULUM_SIZES["quick" if args.quick else "default"]
    if CURRICULUM_RUN.is_file():
        print(f"  curriculum: {CURRICULUM_RUN.name} ({course['run']['total_steps']:,} environment steps, a population "
              f"of {course['population']['size']}, a generation every {course['population']['generation_every']} "
              f"iteration(s)) -> {out / 'curriculum'}/")
    if ga3c is None and not args.no_ga3c:
        print(f"  GA3C-CADRL checkpoint not found, ranking {main} instead: {GA3C_WHERE}")
    resumed = (out / TIMES_NAME).is_file()  # a finished demo was here: its parts resume from what they kept
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    parts: dict[str, float] = {}
    started = datetime.datetime.now().isoformat(timespec="seconds")
    t0 = time.perf_counter()
    sens = run_sensitivity(
        main, ranges=ranges,
        protocol=Protocol(episodes=size["episodes"], maps=size["maps"], end_on_collision=True, num_envs=64),
        sweep=size["sweep"], executor=args.executor, workers=args.workers, address=args.address,
        out_dir=out / "sensitivity", progress=not args.no_progress,
    )
    sens_paths = write_sensitivity(sens, out / "sensitivity")
    parts["sensitivity"] = time.perf_counter() - t0
    matrix = run_matrix(
        robots, pedestrians, moderate,
        Protocol(episodes=size["matrix_episodes"], maps=size["matrix_episodes"], num_envs=64),
        executor=args.executor, workers=args.workers, address=args.address, out_dir=out / "matrix",
        progress=not args.no_progress,
    )
    matrix_paths = write_matrix(matrix, out / "matrix")
    parts["matrix"] = time.perf_counter() - t0 - parts["sensitivity"]
    print()
    print(to_markdown(sens).split("## Sweeps")[0].rstrip())
    t1 = time.perf_counter()
    run_dir = _curriculum_run(args, out) if CURRICULUM_RUN.is_file() else None
    parts["curriculum"] = time.perf_counter() - t1
    wall = time.perf_counter() - t0
    times = _record_times(out, {"started": started,
                                "run": "resumed" if resumed else "first", "wall_s": round(wall, 1),
                                "parts_s": {k: round(v, 1) for k, v in parts.items()},
                                "load_at_start": None if load is None else round(load, 2), "cpus": os.cpu_count(),
                                "quick": bool(args.quick)})
    index = out / "README.md"
    index.write_text(
        "# marl-evo demo\n\n"
        + _times_table(times) + "\n"
        f"Sensitivity ranking of `{main}`: [sensitivity.md](sensitivity/sensitivity.md), "
        "![sensitivity](sensitivity/sensitivity.png)\n\n"
        "Policy matrix: [matrix.md](matrix/matrix.md), ![matrix](matrix/matrix.png)\n"
        + ("\nPopulation curriculum, a short run: ![curriculum](curriculum/curriculum.png)\n" if run_dir else ""),
        encoding="utf-8",
    )
    print()
    print(f"done in {wall:.0f} s. Report: {index}")
    print(f"  sensitivity: {sens_paths['markdown']}, {sens_paths['png']}, {sens_paths['json']}")
    print(f"  matrix:      {matrix_paths['markdown']}, {matrix_paths['png']}, {matrix_paths['json']}")
    if run_dir is not None:
        print(f"  curriculum:  {run_dir / 'curriculum.png'}, {run_dir / 'curriculum.jsonl'}, policy {run_dir / 'policy.pt'}")
    return 0


TIMES_NAME = "demo_times.jsonl"
"""One line per finished demo in its output folder: when, first or resumed run, wall time per part, load."""


def _record_times(out: Path, record: dict[str, Any]) -> list[dict[str, Any]]:
    """Append ``record`` to the output folder's demo_times.jsonl; every record so far."""
    path = out / TIMES_NAME
    with path.open("a", encoding="utf-8") as fh:
        fh.write(json.dumps(record) + "\n")
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def _times_table(times: list[dict[str, Any]]) -> str:
    """The demo's own wall times, first run and resumed runs apart (Markdown)."""
    lines = ["| run | started | wall time | sensitivity | matrix | curriculum | load at start (CPUs) |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for t in times:
        p = t.get("parts_s", {})
        load = "-" if t.get("load_at_start") is None else f"{t['load_at_start']:.1f}"
        lines.append(f"| {t['run']}{' (--quick)' if t.get('quick') else ''} | {t['started']} | {t['wall_s']:.0f} s | "
                     f"{p.get('sensitivity', 0):.0f} s | {p.get('matrix', 0):.0f} s | {p.get('curriculum', 0):.0f} s | "
                     f"{load} ({t.get('cpus')}) |")
    return "Wall time of this demo, measured by itself (a resumed run reuses what the first one kept):\n\n" + "\n".join(lines) + "\n"


def _curriculum_run(args: argparse.Namespace, out: Path) -> Path:
    """Train the short population-curriculum run into ``out/curriculum`` (resumed if there) and print its
    last population record; scoring episodes run in this process unless --workers or --executor say."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.training import train

    run_dir = out / "curriculum"
    config = curriculum_demo_config(run_dir, quick=args.quick)
    print()
    print(f"population curriculum: {CURRICULUM_RUN.name}, {config['total_steps']:,} environment steps -> {run_dir}/")
    train(config, out, name=run_dir.name, quiet=args.no_progress, evaluate=False, executor=args.executor,
          workers=args.workers or 0, address=args.address)
    records = read_log(run_dir)
    if records:
        print(f"  last update: {population_line(records[-1])}")
    print(f"  picture: {run_dir / 'curriculum.png'}")
    return run_dir


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo",
        help="the main job on the defaults: a small sensitivity ranking, policy matrix and curriculum run, "
        "with pictures",
        description="Run a small sensitivity ranking (GA3C-CADRL if its checkpoint is found) and a small "
        "robot-vs-pedestrian matrix of the available policies, then a short training run of the population "
        "curriculum (policies/curriculum_population.toml with a budget of minutes) into OUT/curriculum with "
        "its curriculum.png; write Markdown, JSON and PNG reports under OUT and print where they are. A few "
        "minutes on two cores; rerunning resumes.",
    )
    p.add_argument("--out", default="marl-evo-demo", help="output folder (default: marl-evo-demo)")
    p.add_argument("--ga3c", default=None,
                   help="GA3C-CADRL checkpoint prefix (default: look in $MARL_EVO_SHARED/ga3c_cadrl/, else "
                   "../shared/ga3c_cadrl/ or ./shared/ga3c_cadrl/ from the working directory)")
    p.add_argument("--no-ga3c", action="store_true", help="leave GA3C-CADRL out")
    p.add_argument("--quick", action="store_true", help="tiny sizes (seconds; for checking the set-up)")
    add_executor_arguments(p)
    p.set_defaults(func=cmd_demo)
    return p
