"""``marl-evo curriculum-plot RUN``: draw a run's curriculum.jsonl as curriculum.png."""

from __future__ import annotations

import argparse

from marl_evo.curriculum.plot import plot_curriculum


def cmd_curriculum_plot(args: argparse.Namespace) -> int:
    out = plot_curriculum(args.run, args.out)
    print(f"wrote {out}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "curriculum-plot",
        help="draw a curriculum run's levels, training PerfScore, population and archive as curriculum.png",
        description="Read RUN/curriculum.jsonl (one record per curriculum update) and draw four panels: each "
        "variable's level over training, the training PerfScore against the gate, the population's spread "
        "per variable, and the archive of scored configs (fitness against hardness).",
    )
    p.add_argument("run", help="a run folder holding curriculum.jsonl, or the curriculum.jsonl file itself")
    p.add_argument("--out", default=None, help="PNG file to write (default: curriculum.png beside the log)")
    p.set_defaults(func=cmd_curriculum_plot)
    return p
