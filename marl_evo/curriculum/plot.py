"""``curriculum.png`` from a run's ``curriculum.jsonl``: four panels.

1. each variable's level over training (0: its easiest step, 1: its hardest, in the order the
   curriculum walks; for a population or a buffer, the mean over its members);
2. the training episodes' paper PerfScore (summed to the first collision; the mean between updates;
   for ECT also the gate window's mean and lower bound) against the gate (a mark at the edge when the
   gate lies far outside the data);
3. the population's spread per variable (interquartile band and median of the members' positions);
4. the archive: every scored config's fitness against its hardness, coloured by environment step
   (hardness: the ranking-weighted position of the most hurtful variables; fitness: learnability,
   1 at the gate, times 1 + w x hardness; `marl_evo.curriculum.population`).

Levels are drawn at their exact values: lines of variables at the same level nest, widest first.

matplotlib is imported inside `plot_curriculum`, with the non-interactive Agg backend.
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path
from typing import Any

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum.log import read_log

__all__ = ["plot_curriculum"]


def _series(records: list[dict[str, Any]], get) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    for r in records:
        y = get(r)
        if y is not None:
            xs.append(r["step"])
            ys.append(y)
    return xs, ys


def _targets(ax, records: list[dict[str, Any]], colours: dict[str, Any]) -> None:
    """ECT: the target variable over training (ranking order top-down), a mark at each iteration."""
    order = list(records[-1].get("ranking") or DESIGN_VARIABLES)
    row = {n: len(order) - 1 - i for i, n in enumerate(order)}
    for prev, rec in pairwise(records):
        t = prev.get("target")
        if t is not None:
            ax.plot([prev["step"], rec["step"]], [row[t], row[t]], color=colours[t], lw=6, solid_capstyle="butt")
        if t is not None and rec.get("event") in ("iteration", "next", "done"):
            ax.plot([rec["step"]], [row[t]], "k|", ms=14)
    ax.set_yticks(range(len(order)))
    ax.set_yticklabels([n.replace("_", " ") for n in reversed(order)], fontsize=8)
    ax.set_ylim(-0.6, len(order) - 0.4)
    ax.set_title("ECT target variable (ranking order, top first); | = an iteration done", fontsize=10)


_LEVEL_WIDTHS = (7.0, 5.8, 4.6, 3.6, 2.7, 1.9, 1.2)
"""Line widths of the seven variables' levels: a line at the same level as an earlier one shows inside it."""


def _gate_line(ax: Any, gate: float) -> None:
    """The gate as a red line where it lies within the data's range; beyond it, a mark at the panel's
    edge with its value (a far gate would squash the data into a thin band)."""
    lows, highs = ax.dataLim.y0, ax.dataLim.y1
    if not (lows <= highs) or lows - 0.25 * (highs - lows + 1e-9) <= gate <= highs + 0.25 * (highs - lows + 1e-9):
        ax.axhline(gate, color="tab:red", lw=1.0, label=f"gate {gate:g}")
        return
    above = gate > highs
    ax.annotate(f"gate {gate:g} {'above' if above else 'below'} the panel", xy=(0.99, 0.98 if above else 0.02),
                xycoords="axes fraction", ha="right", va="top" if above else "bottom", color="tab:red", fontsize=8,
                arrowprops=None)
    ax.plot([], [], color="tab:red", lw=1.0, label=f"gate {gate:g} (off the scale)")


def plot_curriculum(log: str | Path, out: str | Path | None = None) -> Path:
    """Draw the four panels from ``log`` (a curriculum.jsonl or a run folder) into ``out`` (default:
    curriculum.png beside the log)."""
    import matplotlib

    matplotlib.use("Agg")
    # lazy: these pull in torch, which importing this module does not
    import matplotlib.pyplot as plt

    from marl_evo.evaluation.report import save_figure

    log = Path(log)
    records = read_log(log)
    if not records:
        raise ValueError(f"{log}: the curriculum log holds no records yet")
    if out is None:
        out = (log if log.is_dir() else log.parent) / "curriculum.png"
    name = records[-1].get("curriculum", "curriculum")
    colours = {n: plt.get_cmap("tab10")(i) for i, n in enumerate(DESIGN_VARIABLES)}
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))

    ax = axes[0, 0]
    drawn = False
    for i, n in enumerate(DESIGN_VARIABLES):
        xs, ys = _series(records, lambda r, n=n: (r.get("levels") or {}).get(n))
        if xs:
            style = "steps-post" if name == "ect" else "default"
            # exact values (no offset): variables at the same level nest, the first drawn widest
            ax.plot(xs, ys, drawstyle=style, color=colours[n], label=n.replace("_", " "),
                    lw=_LEVEL_WIDTHS[i % len(_LEVEL_WIDTHS)], solid_capstyle="butt")
            drawn = True
    if drawn:
        ax.legend(fontsize=7, loc="best")
    else:
        ax.text(0.5, 0.5, "levels drawn afresh for every episode", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylim(-0.05, 1.05)
    ax.set_title("level of each variable (0 easiest, 1 hardest step; equal levels nest, widest first)", fontsize=10)
    ax.set_xlabel("environment steps")

    ax = axes[0, 1]
    xs, ys = _series(records, lambda r: r.get("train", {}).get("perfscore"))
    ax.plot(xs, ys, ".", color="tab:gray", ms=3, label="training episodes since last update")
    xs, ys = _series(records, lambda r: (r.get("window") or {}).get("mean"))
    if xs:
        ax.plot(xs, ys, color="tab:blue", lw=1.4, label="gate window: mean")
    xs, ys = _series(records, lambda r: (r.get("window") or {}).get("lower"))
    if xs:
        ax.plot(xs, ys, color="tab:blue", lw=0.8, ls="--", label="gate window: lower bound")
    gate = next((r["gate"] for r in reversed(records) if r.get("gate") is not None), None)
    if gate is not None:
        _gate_line(ax, gate)
    ax.set_title("training episodes: paper PerfScore (summed to the first collision)", fontsize=10)
    ax.set_xlabel("environment steps")
    ax.legend(fontsize=7, loc="best")

    ax = axes[1, 0]
    spread = [r for r in records if r.get("spread")]
    if spread:
        steps = [r["step"] for r in spread]
        for n in DESIGN_VARIABLES:
            q = [r["spread"][n] for r in spread]
            ax.fill_between(steps, [v[1] for v in q], [v[3] for v in q], color=colours[n], alpha=0.18, lw=0)
            ax.plot(steps, [v[2] for v in q], color=colours[n], lw=1.2, label=n.replace("_", " "))
        ax.legend(fontsize=7, loc="best")
        ax.set_ylim(-0.05, 1.05)
        ax.set_title("population (or buffer) spread per variable: median and quartiles", fontsize=10)
    elif any(r.get("target") is not None or r.get("finished") for r in records):
        _targets(ax, records, colours)
    else:
        ax.text(0.5, 0.5, "no population: one config at a time" if name != "uniform" else "uniform over the ranges",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_title("population spread per variable", fontsize=10)
    ax.set_xlabel("environment steps")
    ax.set_xlim(axes[0, 0].get_xlim())

    ax = axes[1, 1]
    scored = [e for r in records for e in r.get("scored", [])]
    if scored:
        sc = ax.scatter([e["hardness"] for e in scored], [e["fitness"] for e in scored],
                        c=[e.get("step", 0) for e in scored], cmap="viridis", s=10, alpha=0.7)
        fig.colorbar(sc, ax=ax, label="environment steps")
        ax.set_xlabel("hardness: position of the most hurtful variables, weighted by their rank (0 easiest, 1 hardest)",
                      fontsize=8)
        ax.set_ylabel("fitness = learnability x (1 + w x hardness)", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no configs scored", ha="center", va="center", transform=ax.transAxes)
    ax.set_title(f"archive: {len(scored)} scored configs (learnability: 1 where the learner is at the gate)", fontsize=10)

    last = records[-1]
    fig.suptitle(f"curriculum '{name}': {len(records)} updates to step {last['step']:,}, "
                 f"{last.get('scoring_steps', 0):,} scoring steps", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, out)
