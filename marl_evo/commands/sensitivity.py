"""``marl-evo sensitivity``: the paper's ranking of the design variables by PerfScore, with the 5-point sweep."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from marl_evo.commands.common import add_executor_arguments, check_executor_arguments, split_specs
from marl_evo.config import VariableRanges, paper_ranges


def cmd_sensitivity(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.plan import Protocol, check_points
    from marl_evo.evaluation.sensitivity import (
        PROTOCOLS,
        run_sensitivity,
        sensitivity_points,
        to_markdown,
        write_report,
    )

    size = dict(PROTOCOLS[args.protocol])
    if args.maps is not None:
        size["maps"] = args.maps
    if args.episodes is not None:
        size["episodes"] = args.episodes
    protocol = Protocol(
        episodes=size["episodes"], maps=size["maps"], seed=args.seed,
        end_on_collision=args.episode_end == "collision", num_envs=args.num_envs,
    )
    check_executor_arguments(args)
    ranges = paper_ranges() if args.ranges is None else VariableRanges.from_toml(args.ranges)
    variables = split_specs(args.variables) or None
    points, _ = sensitivity_points(args.policy, ranges, variables, args.sweep, args.pedestrian_policy)
    check_points(points)  # bad specs and variables fail here, before any episode
    out = Path(args.out)
    print(f"sensitivity of {args.policy}: {len(points)} points x {protocol.episodes} episodes on {protocol.maps} maps "
          f"= {len(points) * protocol.episodes} episodes -> {out}")
    t0 = time.perf_counter()
    result = run_sensitivity(
        args.policy, ranges=ranges, variables=variables, protocol=protocol, sweep=args.sweep,
        pedestrians=args.pedestrian_policy, executor=args.executor, workers=args.workers, address=args.address,
        out_dir=out, progress=not args.no_progress,
    )
    wall = time.perf_counter() - t0
    paths = write_report(result, out)
    (out / "timing.json").write_text(json.dumps({"wall_time_s": wall, "episodes": len(points) * protocol.episodes}) + "\n")
    print(to_markdown(result))
    print(f"{wall:.1f} s; wrote {paths['json']}, {paths['markdown']}, {paths['png']}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.sensitivity_compare import compare_markdown, load_result, plot_comparison

    results = [load_result(r) for r in args.results]
    labels = split_specs(args.labels) if args.labels else None
    if labels is not None and len(labels) != len(results):
        raise ValueError(f"--labels: {len(labels)} label(s) for {len(results)} result(s); give one per result")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = compare_markdown(results, labels)
    (out / "sensitivity-compare.md").write_text(text)
    png = plot_comparison(results, out / "sensitivity-compare.png", labels)
    print(text)
    print(f"wrote {out / 'sensitivity-compare.md'}, {png}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    c = subparsers.add_parser(
        "sensitivity-compare",
        help="sensitivity rankings of several policies side by side (did training shrink the gaps?)",
        description="Read the sensitivity.json of two or more `marl-evo sensitivity` runs of the same protocol "
        "(e.g. the published GA3C-CADRL and its fine-tune) and write OUT/sensitivity-compare.md (each variable's "
        "gap with its interval and rank per policy, the paper's figure beside them) and a grouped bar chart .png.",
    )
    c.add_argument("results", nargs="+", help="sensitivity output folders or their sensitivity.json files")
    c.add_argument("--out", required=True, help="output folder")
    c.add_argument("--labels", default=None, help="comma-separated labels, one per result (default: from the specs)")
    c.set_defaults(func=cmd_compare)

    p = subparsers.add_parser(
        "sensitivity",
        help="rank the design variables by how much they change a policy's PerfScore (the paper's table)",
        description="For each design variable, evaluate the policy at the easiest and the hardest end of its "
        "range with the other variables at their moderate level, over M maps x E episodes (episode k on map "
        "k mod M, the same seeds for every point), and rank the variables by |PerfScore(easiest) - "
        "PerfScore(hardest)|. A sweep over each variable's range gets a fitted line. Writes OUT/sensitivity.json, "
        ".md and .png; finished chunks are kept in OUT/chunks.jsonl, so rerunning the same command resumes.",
    )
    p.add_argument("--policy", required=True, help="the robot's policy spec (see `marl-evo evaluate --help`)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--protocol", choices=("small", "paper"), default="small",
                   help="size: small = 10 maps x 50 episodes per point; paper = 500 maps x 5000 episodes (default: small)")
    p.add_argument("--maps", type=int, default=None, help="maps per point (overrides --protocol)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per point (overrides --protocol)")
    p.add_argument("--sweep", type=int, default=5,
                   help="values per variable for the fitted line, ends included (0: the two ends only; default: 5)")
    p.add_argument("--variables", default=None, help="comma-separated design variables (default: all seven)")
    p.add_argument("--episode-end", choices=("collision", "time"), default="collision",
                   help="collision: end an episode at its first collision, as training does (PerfScore in about "
                   "[-1.3, 1], the paper's scale); time: count collisions and go on to the goal or time limit "
                   "(default: collision)")
    p.add_argument("--pedestrian-policy", default=None,
                   help="drive every pedestrian with this spec (default: the config's scripted mix)")
    p.add_argument("--ranges", default=None, help="ranges TOML (default: the paper's training ranges)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default: 0)")
    p.add_argument("--num-envs", type=int, default=128, help="episodes simulated side by side (default: 128)")
    add_executor_arguments(p)
    p.set_defaults(func=cmd_sensitivity)
    return p
