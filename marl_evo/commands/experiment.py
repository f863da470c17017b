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
from typing import Any

from marl_evo.commands.common import split_specs
from marl_evo.policies.registry import spec_label

DEFAULT_POLICIES = ("straight", "wp+straight", "mpc", "wp+mpc")


def _pooled_row(result: dict[str, Any], multi_goal: bool) -> list[str]:
    """The table's last row: each policy's success over all runs of all cells [95% Wilson], its
    collisions per the paper's run count, and the mean of the paper's figures."""
    from marl_evo.evaluation.rollout import wilson_interval

    per, rows = result["paper_runs"], result["rows"]
    cells = ["**all**"] + ([""] if multi_goal else []) + [""]
    solvable = [v for r in rows for v in (r.get("ceiling") or {}).get("solvable", [])]
    certified = sum(v is True for v in solvable)
    if any("ceiling" in r for r in rows):
        cells.append(_ceiling_text(certified, len(solvable) - sum(v is False for v in solvable), len(solvable)))
    for s in result["policies"]:
        k = sum(r["policies"][s]["summary"]["success"]["count"] for r in rows)
        n = sum(r["policies"][s]["summary"]["runs"] for r in rows)
        c = sum(r["policies"][s]["summary"]["collisions_total"] for r in rows)
        low, high = wilson_interval(k, n)
        share = f" ({k / certified:.2f})" if certified else ""
        cells.append(f"**{100 * k / n:.0f}%**{share} [{100 * low:.0f}-{100 * high:.0f}] / {c} ({c * per / n:.1f} per {per})")
    for i in range(len(result["paper_methods"])):
        values = [r["paper"][i] for r in rows if r.get("paper") and i < len(r["paper"]) and r["paper"][i] is not None]
        if not values:
            cells.append("-")
            continue
        mean = sum(values) / len(values)
        cells.append(f"{mean:.1f}" if result["metric"] == "collisions" else f"{100 * mean:.0f}%")
    return cells


def _ceiling_text(certified: int, possible: int, n: int) -> str:
    if not n:
        return "-"
    text = f"{100 * certified / n:.0f}%"
    return text if possible == certified else f"{text} ({100 * possible / n:.0f}%)"


def to_markdown(result: dict[str, Any]) -> str:
    """Our table (success with 95% intervals, collisions) and the paper's figures beside it."""
    specs = result["policies"]
    paper = result["paper_methods"]
    per = result["paper_runs"]
    rows = result["rows"]
    multi_goal = len({r["goal"] for r in rows}) > 1
    head = ["cell"] + (["goal"] if multi_goal else []) + ["time limit [s]"]
    with_ceiling = any("ceiling" in r for r in rows)
    head += ["ceiling: solvable (at most)"] if with_ceiling else []
    head += [f"{spec_label(s)}: success (of ceiling) / collisions" for s in specs] + [f"paper {m}" for m in paper]
    title = (f"# {result['suite']} suite: {result['runs']} runs per cell (seeds {result['seed']}.."
             f"{result['seed'] + result['runs'] - 1})")
    lines = [title, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["cell"]] + ([str(r["goal"] + 1)] if multi_goal else []) + [f"{r['time_limit']:g}"]
        certified = None
        if with_ceiling:
            c = r["ceiling"]["summary"]
            certified = c["certified"]["count"]
            cells.append(_ceiling_text(certified, c["proven"]["count"], c["episodes"]))
        for s in specs:
            m = r["policies"][s]["summary"]
            ok = m["success"]
            coll = m["collisions_total"] * per / m["runs"]
            share = f" ({ok['count'] / certified:.2f})" if certified else ""
            cells.append(f"{100 * ok['rate']:.0f}%{share} [{100 * ok['low']:.0f}-{100 * ok['high']:.0f}] / "
                         f"{m['collisions_total']} ({coll:.1f} per {per})")
        papers = r.get("paper") or []
        papers_c = r.get("paper_collisions") or []
        for i in range(len(paper)):
            value = papers[i] if i < len(papers) else None
            text = "-" if value is None else (f"{value}" if result["metric"] == "collisions" else f"{100 * value:.0f}%")
            if i < len(papers_c):
                text += f" / {papers_c[i]}"
            cells.append(text)
        lines.append("| " + " | ".join(cells) + " |")
    if len(rows) > 1:
        lines.append("| " + " | ".join(_pooled_row(result, multi_goal)) + " |")
    note = (f"Collisions: contact events with walls or agents, summed over the runs (and scaled to the "
            f"paper's {per} runs). Success: the goal within the time limit without a collision. All: every "
            "run of every cell pooled (the paper's column: the mean of its cells). Ceiling: the share of the same "
            "runs that a holonomic robot knowing the pedestrians' future solves (certified; in brackets the share "
            "not proven impossible, see docs/ceiling.md); in brackets after a success rate, that rate as a "
            "fraction of the certified ceiling.")
    lines += ["", note]
    walls = [(s, sum(r["policies"][s]["wall_time_s"] for r in rows)) for s in specs]
    lines += ["", "Wall time per policy [s]: " + ", ".join(f"{spec_label(s)} {w:.1f}" for s, w in walls)]
    return "\n".join(lines) + "\n"


def plot(result: dict[str, Any], path: Path) -> None:
    """Ours (bars per policy) and the paper's (hollow bars) per cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from marl_evo.evaluation.report import save_figure

    rows = result["rows"]
    specs = result["policies"]
    paper = result["paper_methods"]
    collisions = result["metric"] == "collisions"
    per = result["paper_runs"]
    n = len(specs) + len(paper)
    x = np.arange(len(rows))
    width = 0.8 / max(n, 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(rows) + 2), 4.0))
    for i, s in enumerate(specs):
        v = [r["policies"][s]["summary"]["collisions_total"] * per / r["policies"][s]["summary"]["runs"] if collisions
             else r["policies"][s]["summary"]["success"]["rate"] for r in rows]
        ax.bar(x + (i - n / 2 + 0.5) * width, v, width, label=spec_label(s))
    for j, m in enumerate(paper):
        v = []
        for r in rows:
            p = r.get("paper") or []
            v.append(float(p[j]) if j < len(p) else np.nan)
        ax.bar(x + (len(specs) + j - n / 2 + 0.5) * width, v, width, fill=False, hatch="//", label=f"paper {m}")
    ax.set_xticks(x, [f"{r['cell']}" + (f" g{r['goal'] + 1}" if result["start"] == "fixed" else "") for r in rows],
                  rotation=30, ha="right", fontsize=7)
    ax.set_ylabel(f"collisions per {per} runs" if collisions else "success rate")
    ax.set_title(f"{result['suite']} suite")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


def plot_examples(result: dict[str, Any], path: Path, spec: str) -> None:
    """One run per cell of ``spec``: walls, the robot's path, its waypoints, the pedestrians' trails."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from marl_evo.evaluation.report import save_figure
    from marl_evo.render.episode import draw_waypoints

    rows = result["rows"]
    cols = min(5, len(rows))
    fig, axes = plt.subplots((len(rows) + cols - 1) // cols, cols, figsize=(3.2 * cols, 3.2 * ((len(rows) + cols - 1) // cols)),
                             squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, r in zip(axes.ravel(), rows):
        ex = r["policies"][spec]["example"]
        for w in ex["walls"]:
            ax.plot([w[0], w[2]], [w[1], w[3]], "k-", lw=0.7)
        if ex["others"]:
            k = min(len(o) for o in ex["others"])
            trails = np.array([o[:k] for o in ex["others"]])
            for j in range(k):
                ax.plot(trails[:, j, 0], trails[:, j, 1], "-", color="tab:red", lw=0.5, alpha=0.6)
        draw_waypoints(ax, ex["waypoints"])
        ax.plot(ex["robot"][:, 0], ex["robot"][:, 1], "-", color="tab:blue", lw=1.2, label="robot")
        ax.plot(*ex["start"], "bo", ms=4)
        ax.plot(*ex["goal"], "g*", ms=9)
        outcome = r["policies"][spec]["runs"][0]
        ax.set_title(f"{r['cell']}" + (f" g{r['goal'] + 1}" if result["start"] == "fixed" else "")
                     + (" (reached)" if outcome["reached"] else " (not reached)"), fontsize=7)
        ax.set_aspect("equal")
    fig.suptitle(f"{result['suite']} suite, {spec_label(spec)}: run 1 of each cell", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


GIF_FRAMES = 150
"""Most frames of an example GIF (longer runs keep every k-th step)."""


def write_gifs(result: dict[str, Any], out: Path, spec: str) -> list[Path]:
    """An animated GIF of run 1 of each cell (and goal) of ``spec``, recorded by `run_suite` with
    ``gif_spec = spec``: OUT/NAME-ROW-CELL.gif, with the waypoints and the global plan where it has them."""
    import math
    import re

    paths = []
    for i, r in enumerate(result["rows"]):
        recorder = r["policies"][spec]["example"]["recorder"]
        goal = f"-g{r['goal'] + 1}" if result["start"] == "fixed" else ""
        slug = re.sub(r"[^a-z0-9]+", "-", r["cell"].lower()).strip("-")
        path = out / f"{result['suite']}-{i + 1:02d}-{slug}{goal}.gif"
        every = math.ceil(len(recorder.frames) / GIF_FRAMES)
        paths.append(recorder.save_gif(path, fps=5, every=every))
    return paths


def _plain(result: dict[str, Any]) -> dict[str, Any]:
    """The result without the example runs' arrays (JSON-ready)."""
    out = dict(result)
    out["rows"] = [{**r, "policies": {s: {k: v for k, v in p.items() if k != "example"} for s, p in r["policies"].items()}}
                   for r in result["rows"]]
    return out


def cmd_experiment(args: argparse.Namespace) -> int:
    from marl_evo.evaluation.report import write_report_files
    from marl_evo.evaluation.suites import load_suite, run_suite, suite_fingerprint
    from marl_evo.executors import ChunkStore
    from marl_evo.threads import limit_threads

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
    paths = write_report_files(out, suite.name, json.dumps(_plain(result), indent=1), markdown,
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
        "--policies with the same OUT run only the new ones (results are kept per suite, run count, batch size and "
        "policy file, not per code version: after changing the code, use --fresh or a new OUT).",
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
