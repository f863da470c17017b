"""Success by one config variable: where in the ranges a policy fails, beside the ceiling.

A report of `marl-evo evaluate --json` over many configs (``--set STUDY_TOML:uniform``, or repeated
``--config``) holds every config's values. `breakdown` groups its episodes by the value of one variable
(``room_number``, ``pedestrian_speed``, ...): a variable with at most `MAX_DISTINCT` distinct values gets a
row for each, any other ``bins`` rows of about equal numbers of configs. Each row gives, for each report, the
success rate with its 95% Wilson interval, how often the goal was reached and how often anything was hit;
where the reports were run with ``--ceiling``, the ceiling of the row's episodes and each success as a
fraction of it. Several reports must be of the same episodes (as for `marl_evo.evaluation.paired`), so that
their rows compare the same episodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from marl_evo.evaluation.paired import report_episodes, same_episodes
from marl_evo.stats import wilson_interval

__all__ = ["MAX_DISTINCT", "breakdown", "format_breakdown", "numeric_variables", "plot_breakdown"]

MAX_DISTINCT = 8
"""A variable with at most this many distinct values gets a row per value; any other, quantile bins."""


def numeric_variables(report: Mapping[str, Any]) -> list[str]:
    """The config fields of a report's runs that hold one number per config (the ones to break down by)."""
    runs = _runs(report)
    return sorted(k for k in runs[0].get("config", {})
                  if all(_as_number(r.get("config", {}).get(k)) is not None for r in runs))


def _as_number(value: Any) -> float | None:
    """A config value as a number (the reports write an infinite convexity as "inf"), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if value in ("inf", "-inf"):
        return float(value)
    return None


def _runs(report: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    runs = report.get("runs")
    if not runs:
        raise ValueError("a breakdown needs a report over several configs (evaluate --set, or --config repeated); "
                         "this one has a single config")
    return runs


def _groups(values: np.ndarray, bins: int) -> tuple[np.ndarray, list[str]]:
    """Group index per config and the groups' labels."""
    distinct = np.unique(values)
    if len(distinct) <= MAX_DISTINCT:
        labels = [_number(v) for v in distinct]
        return np.searchsorted(distinct, values), labels
    finite = values[np.isfinite(values)]
    edges = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, bins + 1)))
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
    labels = [f"[{_number(edges[i])}, {_number(edges[i + 1])}{']' if i == len(edges) - 2 else ')'}"
              for i in range(len(edges) - 1)]
    return index, labels


def _number(v: float) -> str:
    if math.isinf(v):
        return "inf"
    return str(int(v)) if float(v).is_integer() else f"{v:.3g}"


def breakdown(reports: Sequence[Mapping[str, Any]], variable: str, bins: int = 4,
              names: Sequence[str] | None = None) -> dict[str, Any]:
    """Rows of success (and ceiling) by the value of ``variable``; see the module docstring.

    Returns ``{"variable", "policies", "ceiling" (bool), "rows": [{"value", "configs", "episodes",
    "ceiling" (rate or None), "policies": {name: {"success", "low", "high", "of_ceiling", "reached",
    "collided"}}}]}``. A ValueError names what does not fit (unknown variable, reports of other episodes).
    """
    if not reports:
        raise ValueError("breakdown: no reports given")
    if not isinstance(bins, int) or bins < 1:
        raise ValueError(f"bins = {bins!r}: expected an integer >= 1")
    allowed = numeric_variables(reports[0])
    if variable not in allowed:
        raise ValueError(f"variable {variable!r}: expected one of {allowed}")
    episodes = [report_episodes(r) for r in reports]
    for i, other in enumerate(episodes[1:], 1):
        same_episodes(episodes[0], other, f"reports 1 and {i + 1}")
    names = list(names) if names is not None else [str(r.get("policy", f"report {i + 1}")) for i, r in enumerate(reports)]
    if len(names) != len(reports):
        raise ValueError(f"{len(names)} names for {len(reports)} reports")
    runs = _runs(reports[0])
    values = np.array([_as_number(r["config"][variable]) for r in runs])
    group, labels = _groups(values, bins)
    has_ceiling = all("solvable" in ep for eps in episodes for _, _, ep in eps)
    rows = []
    for g, label in enumerate(labels):
        mine = set(np.flatnonzero(group == g).tolist())
        first = [ep for k, _, ep in episodes[0] if k in mine]  # the same episodes in every report
        n = len(first)
        solvable = sum(bool(ep["solvable"]) for ep in first) if has_ceiling else 0
        row: dict[str, Any] = {"value": label, "configs": len(mine), "episodes": n,
                               "ceiling": solvable / n if has_ceiling and n else None, "policies": {}}
        for name, eps in zip(names, episodes):
            picked = [ep for k, _, ep in eps if k in mine]
            wins = sum(bool(ep["success"]) for ep in picked)
            low, high = wilson_interval(wins, n)
            row["policies"][name] = {
                "success": wins / n if n else math.nan, "low": low, "high": high,
                "of_ceiling": (wins / solvable) if has_ceiling and solvable else None,
                "reached": sum(bool(ep["reached"]) for ep in picked) / n if n else math.nan,
                "collided": sum((ep["pedestrian_collisions"] > 0) or (ep["wall_collisions"] > 0) for ep in picked) / n
                if n else math.nan,
            }
        rows.append(row)
    return {"variable": variable, "policies": names, "ceiling": has_ceiling, "rows": rows}


def format_breakdown(result: Mapping[str, Any]) -> str:
    """A Markdown table of `breakdown`: one row per value, for each report its success [95%] (and fraction
    of the ceiling), reached and any collision."""
    names = result["policies"]
    head = [result["variable"], "configs", "episodes"] + (["ceiling"] if result["ceiling"] else [])
    for name in names:
        head += [f"{name}: success [95%]"] + (["of ceiling"] if result["ceiling"] else []) + ["reached", "any collision"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" + "---:|" * (len(head) - 1)]
    for row in result["rows"]:
        cells = [row["value"], str(row["configs"]), str(row["episodes"])]
        if result["ceiling"]:
            cells.append(f"{row['ceiling']:.1%}")
        for name in names:
            p = row["policies"][name]
            cells.append(f"{p['success']:.1%} [{p['low'] * 100:.0f}-{p['high'] * 100:.0f}]")
            if result["ceiling"]:
                cells.append("-" if p["of_ceiling"] is None else f"{p['of_ceiling']:.2f}")
            cells += [f"{p['reached']:.0%}", f"{p['collided']:.0%}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_breakdown(result: Mapping[str, Any], path: str) -> None:
    """A bar chart of `breakdown`: for each row, every report's success with its 95% interval, and the
    row's ceiling as a black outline behind them (where the reports have one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_evo.evaluation.report import save_figure

    rows, names = result["rows"], result["policies"]
    x = np.arange(len(rows))
    width = 0.8 / max(len(names), 1)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(rows) * max(1, len(names)) ** 0.5 + 2), 3.6))
    if result["ceiling"]:
        ax.bar(x, [r["ceiling"] for r in rows], 0.9, fill=False, edgecolor="black", linewidth=1.2,
               label="ceiling (solvable, certified)")
    for i, name in enumerate(names):
        mean = np.array([r["policies"][name]["success"] for r in rows])
        low = np.array([r["policies"][name]["low"] for r in rows])
        high = np.array([r["policies"][name]["high"] for r in rows])
        ax.bar(x - 0.4 + width * (i + 0.5), mean, width, yerr=np.stack([mean - low, high - mean]), capsize=2,
               label=name)
    ax.set_xticks(x, [f"{r['value']}\n({r['episodes']})" for r in rows])
    ax.set_xlabel(f"{result['variable']} (episodes)")
    ax.set_ylabel("collision-free success")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    save_figure(fig, path)
