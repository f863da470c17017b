"""``marl-evo demo``: the main job on the built-in defaults, a small sensitivity ranking and a small matrix.

The ranking evaluates the published GA3C-CADRL when its checkpoint is given or found (``--ga3c``, or
``../shared/ga3c_cadrl`` next to the working directory), else a shipped policy, else the classical
MPC controller; the matrix puts straight, the classical MPC, GA3C-CADRL and the shipped policies
against every pedestrian controller. A few minutes on two cores; rerunning resumes.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from marl_evo.commands.common import (
    add_executor_arguments,
    check_executor_arguments,
    find_ga3c,
    shipped_policies,
)

SIZES = {
    "default": {"maps": 20, "episodes": 200, "sweep": 5, "matrix_episodes": 50},
    "quick": {"maps": 2, "episodes": 4, "sweep": 0, "matrix_episodes": 4},
}


def cmd_demo(args: argparse.Namespace) -> int:
    from marl_evo.config import paper_ranges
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
    if ga3c is None and not args.no_ga3c:
        print("  (GA3C-CADRL checkpoint not found: pass --ga3c PREFIX, e.g. ../shared/ga3c_cadrl/network_01900000)")
    t0 = time.perf_counter()
    sens = run_sensitivity(
        main, ranges=ranges,
        protocol=Protocol(episodes=size["episodes"], maps=size["maps"], end_on_collision=True, num_envs=64),
        sweep=size["sweep"], executor=args.executor, workers=args.workers, address=args.address,
        out_dir=out / "sensitivity", progress=not args.no_progress,
    )
    sens_paths = write_sensitivity(sens, out / "sensitivity")
    matrix = run_matrix(
        robots, pedestrians, moderate,
        Protocol(episodes=size["matrix_episodes"], maps=size["matrix_episodes"], num_envs=64),
        executor=args.executor, workers=args.workers, address=args.address, out_dir=out / "matrix",
        progress=not args.no_progress,
    )
    matrix_paths = write_matrix(matrix, out / "matrix")
    wall = time.perf_counter() - t0
    index = out / "README.md"
    index.write_text(
        "# marl-evo demo\n\n"
        f"Ran in {wall:.0f} s. Sensitivity ranking of `{main}`: [sensitivity.md](sensitivity/sensitivity.md), "
        "![sensitivity](sensitivity/sensitivity.png)\n\n"
        "Policy matrix: [matrix.md](matrix/matrix.md), ![matrix](matrix/matrix.png)\n",
        encoding="utf-8",
    )
    print()
    print(to_markdown(sens).split("## Sweeps")[0].rstrip())
    print()
    print(f"done in {wall:.0f} s. Report: {index}")
    print(f"  sensitivity: {sens_paths['markdown']}, {sens_paths['png']}, {sens_paths['json']}")
    print(f"  matrix:      {matrix_paths['markdown']}, {matrix_paths['png']}, {matrix_paths['json']}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo",
        help="the main job on the defaults: a small sensitivity ranking and policy matrix, with pictures",
        description="Run a small sensitivity ranking (GA3C-CADRL if its checkpoint is found) and a small "
        "robot-vs-pedestrian matrix of the available policies, write Markdown, JSON and PNG reports under "
        "OUT and print where they are. A few minutes on two cores; rerunning resumes.",
    )
    p.add_argument("--out", default="marl-evo-demo", help="output folder (default: marl-evo-demo)")
    p.add_argument("--ga3c", default=None, help="GA3C-CADRL checkpoint prefix (default: look in ../shared/ga3c_cadrl)")
    p.add_argument("--no-ga3c", action="store_true", help="leave GA3C-CADRL out")
    p.add_argument("--quick", action="store_true", help="tiny sizes (seconds; for checking the set-up)")
    add_executor_arguments(p)
    p.set_defaults(func=cmd_demo)
    return p
