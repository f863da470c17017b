"""``marl-evo experiment static|dynamic|complex``: the paper's experiment suites for policy specs.

Writes OUT/NAME.json (every cell, every run), OUT/NAME.md (our table with the paper's figures beside
it), OUT/NAME.png (ours beside the paper's) and OUT/NAME-examples.png (one run per cell: walls, the
robot's path, its waypoints, the pedestrians' trails); with ``--gif`` also OUT/NAME-ROW-CELL.gif, an
animation of that run per cell (marl_evo.render.episode). Every finished (cell, policy) is kept in
OUT/NAME-runs.jsonl as it completes: run again with the same OUT and it resumes, or adds policies to
the table while the others' results are read back.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from marl_evo.commands.common import split_specs
from marl_evo.executors import ChunkStore
from marl_evo.threads import limit_threads

DEFAULT_POLICIES = ("straight", "wp+straight", "mpc", "wp+mpc")


def cmd_experiment(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.report import write_report_files
    from marl_evo.evaluation.suite_report import json_ready, plot, plot_examples, to_markdown, write_gifs
    from marl_evo.evaluation.suites import load_suite, run_suite, suite_fingerprint

    limit_threads(args.threads)
    suite = load_suite(args.suite)
    specs = split_specs(args.policies) or list(DEFAULT_POLICIES)
    out = Path(args.out)
    t0 = time.perf_counter()
    shown = next((s for s in specs if s.startswith("wp+")), specs[0])
    store = ChunkStore(out / f"{suite.name}-runs.jsonl", suite_fingerprint(suite, quick=args.quick, num_envs=args.num_envs))
    result = run_suite(suite, specs, quick=args.quick, num_envs=args.num_envs,
                       progress=None if args.no_progress else print, gif_spec=shown if args.gif else None, store=store,
                       fresh=args.fresh)
    result["wall_time_s"] = round(time.perf_counter() - t0, 1)
    markdown = to_markdown(result)
    paths = write_report_files(out, suite.name, json.dumps(json_ready(result), indent=1), markdown,
                               lambda p: plot(result, p))
    examples = out / f"{suite.name}-examples.png"
    plot_examples(result, examples, shown)
    gifs = write_gifs(result, out, shown) if args.gif else []
    print(markdown)
    print(f"{result['wall_time_s']:.1f} s; wrote {paths['json']}, {paths['markdown']}, {paths['png']}, {examples}"
          + (f" and {len(gifs)} GIF{'s' if len(gifs) != 1 else ''} ({gifs[0].name}, ...)" if gifs else ""))
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "experiment",
        help="run one of the paper's experiment suites (static, dynamic, complex) for policy specs",
        description="The paper's static (longest paths in 10 room maps), dynamic (an empty room with 20, 30, 40 "
        "pedestrians) or complex (campus, forest, two room maps, an irregular room; three goals each) suite, "
        "from envs/suites/NAME.toml or a suite TOML path. Writes OUT/NAME.json, .md, .png and NAME-examples.png. "
        "Each finished (cell, policy) is saved in OUT/NAME-runs.jsonl: the same command again resumes, and more "
        "--policies with the same OUT run only the new ones (results are kept per suite, run count, batch size, "
        "policy file and planner version, not per code version: after changing the code, use --fresh or a new OUT).",
    )
    p.add_argument("suite", help="static, dynamic, complex, or the path of a suite TOML")
    p.add_argument("--policies", default=None,
                   help=f"comma-separated policy specs (default: {','.join(DEFAULT_POLICIES)}); wp+SPEC wraps a "
                   "policy in the hierarchical navigator")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="2 runs of the first cell only (a smoke run)")
    p.add_argument("--num-envs", type=int, default=16, help="runs simulated side by side (default: 16)")
    p.add_argument("--threads", type=int, default=1, help="torch and numba threads (default: 1)")
    p.add_argument("--no-progress", action="store_true", help="print only the final table")
    p.add_argument("--fresh", action="store_true",
                   help="run every (cell, policy) again: delete OUT/NAME-runs.jsonl first (after a code change)")
    p.add_argument("--gif", action="store_true",
                   help="also an animated GIF of run 1 of each cell (OUT/NAME-ROW-CELL.gif) of the example "
                   "policy (the first wp+ spec, else the first): agents, lidar, waypoints and global plan")
    p.set_defaults(func=cmd_experiment)
    return p
