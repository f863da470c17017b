"""``marl-evo compare``: paired differences between two evaluations of the same episodes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marl_evo.commands.common import read_report
from marl_evo.evaluation.paired import OUTCOMES, format_paired, paired_difference


def cmd_compare(args: argparse.Namespace) -> int:
    a, b = read_report(args.a), read_report(args.b)
    rows = []
    for outcome in args.outcome or ["success", "reached"]:
        try:
            rows.append(paired_difference(a, b, outcome, resamples=args.resamples, seed=args.seed, by=args.by))
        except ValueError as exc:
            raise ValueError(f"{args.a} vs {args.b}: {exc}") from None
    name_a, name_b = a.get("policy", args.a), b.get("policy", args.b)
    print(f"A = {name_a}\nB = {name_b}\n")
    print(format_paired(rows, "A", "B"))
    first = rows[0]
    if first["outcome"] == "success":
        print(f"\nsucceeded in A only: {first['only_a']} episodes; in B only: {first['only_b']}")
    if args.json:
        Path(args.json).write_text(json.dumps({"a": args.a, "b": args.b, "rows": rows}, indent=1), encoding="utf-8")
        print(f"wrote {args.json}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "compare",
        help="paired differences between two evaluations of the same episodes",
        description="Compare two reports of `marl-evo evaluate --json` run on the same episodes (the same "
        "--config/--set, --episodes and --seed): the mean of each outcome in A and B and of the per-episode "
        "difference A - B, with a 95%% bootstrap interval over configs (each config's episodes resampled "
        "together; over episodes with --by episode or a single config). Example: marl-evo compare a.json b.json",
    )
    p.add_argument("a", help="report A (evaluate --json)")
    p.add_argument("b", help="report B, of the same episodes")
    p.add_argument("--outcome", action="append", choices=OUTCOMES,
                   help="per-episode outcome; repeat for several (default: success and reached)")
    p.add_argument("--by", choices=("config", "episode"), default="config",
                   help="what the bootstrap resamples (default: config)")
    p.add_argument("--resamples", type=int, default=10_000, help="bootstrap resamples (default: 10000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default: 0)")
    p.add_argument("--json", default=None, help="write the rows here")
    p.set_defaults(func=cmd_compare)
    return p
