"""The report of an experiment suite run (`marl_evo.evaluation.suites.run_suite`): the Markdown table with
the paper's figures beside ours, the bar chart beside the paper's, one example run per cell, and an
animated GIF per cell; `marl-evo experiment` writes them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marl_evo.evaluation.report import save_figure
from marl_evo.evaluation.rollout import wilson_interval
from marl_evo.policies.registry import spec_label
from marl_evo.render.episode import draw_waypoints

__all__ = ["json_ready", "plot", "plot_examples", "to_markdown", "write_gifs"]


def _pooled_row(result: dict[str, Any], multi_goal: bool) -> list[str]:
    """The table's last row: each policy's success over all runs of all cells [95% Wilson], its
    collisions per the paper's run count, and the mean of the paper's figures."""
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


def json_ready(result: dict[str, Any]) -> dict[str, Any]:
    """The result without the example runs' arrays (JSON-ready)."""
    out = dict(result)
    out["rows"] = [{**r, "policies": {s: {k: v for k, v in p.items() if k != "example"} for s, p in r["policies"].items()}}
                   for r in result["rows"]]
    return out


