"""``marl-evo ceiling``: which episodes can be solved at all (the solvability oracle), per config."""

from __future__ import annotations

import argparse
import json
import time

from marl_evo.config import EnvConfig
from marl_evo.executors import progress_bar
from marl_evo.oracle.ceiling import summarize_ceilings
from marl_evo.oracle.store import kept_ceilings
from marl_evo.threads import limit_threads


def cmd_ceiling(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise ValueError(f"--episodes {args.episodes}: expected a positive integer")
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: expected a non-negative integer")
    files = args.config or [None]
    configs = [EnvConfig() if path is None else EnvConfig.from_toml(path) for path in files]
    limit_threads(args.threads)
    seeds = list(range(args.seed, args.seed + args.episodes))
    t0 = time.perf_counter()
    runs = []
    bar = progress_bar(not args.no_progress, len(configs) * len(seeds), 0, "ceiling", "episode")
    try:
        for path, config in zip(files, configs):
            ceilings = kept_ceilings(config, seeds, map_pool=args.map_pool, maps=args.maps,
                                     resolution=args.resolution, refine=args.refine, cache_dir=args.cache,
                                     progress=bar)
            runs.append({"config_file": path, "config": config.replace(end_on_collision=False).to_dict(),
                         "summary": summarize_ceilings(ceilings), "episodes": [c.to_dict() for c in ceilings]})
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    report = {"seeds": [seeds[0], seeds[-1]], "map_pool": args.map_pool, "maps": args.maps,
              "resolution": args.resolution, "refine": args.refine, "wall_time_s": wall, "runs": runs}
    print(f"ceiling: seeds {seeds[0]}..{seeds[-1]}, {len(runs)} config(s), {wall:.1f} s")
    print(format_ceiling_table(runs))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=1)
        print(f"wrote {args.json}")
    return 0


def format_ceiling_table(runs: list[dict]) -> str:
    """A Markdown table: one row per config."""

    def pct(r: dict) -> str:
        return f"{100 * r['rate']:.1f}% [{100 * r['low']:.0f}-{100 * r['high']:.0f}]"

    lines = ["| config | episodes | solvable (certified) | solvable at most (proven) | undecided | walls alone "
             "| earliest arrival [steps, median] | route too long / boxed in / crowd impassable |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for run in runs:
        s = run["summary"]
        arrival = "-" if s["arrival_steps"] is None else f"{s['arrival_steps']['median']:.0f}"
        causes = " / ".join(str(v) for v in s["causes"].values())
        lines.append(f"| {run['config_file'] or 'built-in defaults'} | {s['episodes']} | {pct(s['certified'])} | "
                     f"{pct(s['proven'])} | {s['undecided']} | {pct(s['walls_only'])} | {arrival} | {causes} |")
    return "\n".join(lines)


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "ceiling",
        help="which episodes can be solved at all: the ceiling of every success rate",
        description="For the episodes `marl-evo evaluate` runs with the same --config, --episodes, --seed and "
        "--map-pool/--maps, decide whether a holonomic disc of the robot's radius and top speed that knows the "
        "pedestrians' future could reach the goal in the time limit without any collision (space-time "
        "reachability on a grid). 'certified': a collision-free path was found and checked to be one the "
        "simulator accepts (the 'oracle' policy drives it); 'proven': the share not proven impossible (an upper "
        "bound for every navigator). Episodes where the two differ after refining the grid are 'undecided'. "
        "Results are kept per (config, seed) in the cache folder, so a rerun is instant. Pedestrians that may "
        "react to the robot (policies, social force) are refused: their future is not fixed.",
    )
    p.add_argument("--config", default=None, action="append",
                   help="EnvConfig TOML; repeat for several configs (default: the built-in defaults)")
    p.add_argument("--episodes", type=int, default=100, help="number of episodes (default: 100)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default: 0)")
    p.add_argument("--map-pool", type=int, default=None, help="as in evaluate: draw maps from this many cached maps")
    p.add_argument("--maps", type=int, default=None, help="as in evaluate: episode k runs on map k mod MAPS")
    p.add_argument("--resolution", type=float, default=0.05, help="grid cell side [m] (default: 0.05)")
    p.add_argument("--refine", type=int, default=1,
                   help="halvings of the cell side tried where the bounds differ (default: 1)")
    p.add_argument("--cache", default=None,
                   help="folder of kept results (default: $MARL_EVO_CACHE/ceiling or ~/.cache/marl-evo/ceiling)")
    p.add_argument("--json", default=None, help="write every episode's answer and the summary here")
    p.add_argument("--threads", type=int, default=1, help="numba threads (default: 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_ceiling)
    return p
