"""``marl-evo matrix``: robot policies (rows) against pedestrian controllers (columns)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from marl_evo.commands.common import (
    add_executor_arguments,
    check_executor_arguments,
    shipped_policies,
    split_specs,
)
from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.shared_files import find_ga3c

DEFAULT_PEDESTRIANS = ("static", "linear", "circle", "random_walk", "social_force")


def default_robots() -> list[str]:
    """straight, the classical MPC, the predictive planner, GA3C-CADRL if its checkpoint is found, and
    every shipped policy. (The oracle, which knows the walkers' future, has no future to know among the
    default columns' reacting pedestrians; give it with scripted columns only.)"""
    ga3c = find_ga3c()
    return ["straight", "mpc", "predictive", *([ga3c] if ga3c else []), *shipped_policies()]


def default_pedestrians() -> list[str]:
    """The scripted walkers, the social force model, GA3C-CADRL-driven pedestrians if found, the config mix."""
    ga3c = find_ga3c()
    return [*DEFAULT_PEDESTRIANS, *([ga3c] if ga3c else []), "mix"]


def cmd_matrix(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.matrix import MatrixResult, run_matrix, to_markdown, write_report
    from marl_evo.evaluation.plan import Protocol

    robots = split_specs(args.robots) or default_robots()
    pedestrians = split_specs(args.pedestrians) or default_pedestrians()
    config = paper_ranges().moderate() if args.config is None else EnvConfig.from_toml(args.config)
    protocol = Protocol(episodes=args.episodes, maps=args.maps or args.episodes, seed=args.seed,
                        num_envs=args.num_envs)
    check_executor_arguments(args)
    out = Path(args.out)
    print(f"matrix: {len(robots)} robots x {len(pedestrians)} pedestrian controllers x {args.episodes} episodes -> {out}")
    t0 = time.perf_counter()
    result: MatrixResult = run_matrix(
        robots, pedestrians, config, protocol, executor=args.executor, workers=args.workers,
        address=args.address, out_dir=out, progress=not args.no_progress,
    )
    paths = write_report(result, out)
    print(to_markdown(result))
    print(f"{time.perf_counter() - t0:.1f} s; wrote {paths['json']}, {paths['markdown']}, {paths['png']}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "matrix",
        help="evaluate robot policies against pedestrian controllers (success, collisions, PerfScore)",
        description="Every robot policy (rows) among pedestrians all driven by one controller (columns): "
        "static, linear, circle, random_walk, social_force, a learned policy spec such as ga3c-cadrl:PREFIX, "
        "or 'mix' (the config's scripted mix). Collisions are counted as events; episodes go on to the goal "
        "or the time limit. Writes OUT/matrix.json, .md and a heat-map .png; rerunning resumes.",
    )
    p.add_argument("--robots", default=None,
                   help="comma-separated robot policy specs (default: straight, mpc, predictive, GA3C-CADRL if found, "
                   "shipped policies; 'oracle' only with scripted pedestrian columns)")
    p.add_argument("--pedestrians", default=None,
                   help="comma-separated pedestrian controllers (default: static, linear, circle, random_walk, "
                   "social_force, GA3C-CADRL if found, mix)")
    p.add_argument("--config", default=None, help="EnvConfig TOML (default: the paper's moderate config)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per cell (default: 50)")
    p.add_argument("--maps", type=int, default=None, help="maps per cell, episode k on map k mod M (default: one per episode)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default: 0)")
    p.add_argument("--num-envs", type=int, default=64, help="episodes simulated side by side (default: 64)")
    p.add_argument("--out", required=True, help="output folder")
    add_executor_arguments(p)
    p.set_defaults(func=cmd_matrix)
    return p
