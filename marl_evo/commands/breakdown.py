"""``marl-evo breakdown``: success by one config variable, beside the ceiling."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marl_evo.commands.common import read_report
from marl_evo.evaluation.breakdown import MAX_DISTINCT, breakdown, format_breakdown, plot_breakdown


def cmd_breakdown(args: argparse.Namespace) -> int:
    reports = [read_report(path) for path in args.reports]
    try:
        result = breakdown(reports, args.by, bins=args.bins)
    except ValueError as exc:
        raise ValueError(f"{', '.join(args.reports)}: {exc}") from None
    text = format_breakdown(result)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n", encoding="utf-8")
        print(f"wrote {args.markdown}")
    if args.png:
        plot_breakdown(result, args.png)
        print(f"wrote {args.png}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1), encoding="utf-8")
        print(f"wrote {args.json}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "breakdown",
        help="success by one config variable (which rooms, crowds, speeds a policy fails in), beside the ceiling",
        description="Group the episodes of `marl-evo evaluate --json` reports over many configs (--set, or "
        f"--config repeated) by the value of one config variable: a variable with at most {MAX_DISTINCT} distinct "
        "values gets a row per value, any other --bins rows of about equal numbers of configs. Each row gives "
        "every report's success rate [95% Wilson interval], reached and any collision, and, for reports run "
        "with --ceiling, the ceiling and the fraction of it. Several reports must be of the same episodes. "
        "Example: marl-evo breakdown a.json b.json --by room_number",
    )
    p.add_argument("reports", nargs="+", help="reports of `marl-evo evaluate --json` (of the same episodes)")
    p.add_argument("--by", required=True, help="the config variable, e.g. room_number, pedestrian_speed")
    p.add_argument("--bins", type=int, default=4,
                   help=f"rows for a variable of more than {MAX_DISTINCT} distinct values (default: 4)")
    p.add_argument("--markdown", default=None, help="also write the table here")
    p.add_argument("--png", default=None, help="also draw the rows as bars beside the ceiling here")
    p.add_argument("--json", default=None, help="write the rows here")
    p.set_defaults(func=cmd_breakdown)
    return p
