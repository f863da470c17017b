"""The study's report: every figure computed from the evaluation records, as JSON, Markdown and a PNG.

Per policy and set: mean collision-free success over the set's episodes, the worst 10% (the mean
success of the tenth of configs, at least one, where the policy did worst: SFL's "CVaR" view), reach
rate, collisions per episode and mean episode PerfScore. Per method, each is given as the mean over
training seeds with its 95% Student-t interval (three seeds: the interval is wide, as it should be).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from marl_evo.evaluation.report import save_figure
from marl_evo.evaluation.rollout import mean_interval
from marl_evo.plain_json import json_safe
from marl_evo.policies.registry import spec_label

__all__ = ["METRICS", "build_report", "set_metrics", "to_markdown", "write_report"]

METRICS = (
    ("success", "success"),
    ("worst10", "worst 10%"),
    ("reach", "reach"),
    ("collisions", "collisions / ep."),
    ("perfscore", "PerfScore"),
)
SET_TITLES = {
    "uniform": "(a) configs drawn uniformly over the training ranges",
    "hardest": "(b) each variable at its hardest end, the others moderate",
    "out_of_range": "(c) out of range",
}


def _success(r: Mapping[str, Any]) -> bool:
    return bool(r["reached"]) and r["wall_collisions"] + r["pedestrian_collisions"] == 0


def set_metrics(records_by_config: Mapping[str, Sequence[Mapping[str, Any]]]) -> dict[str, float]:
    """The five figures of one policy on one set (see the module docstring)."""
    per_config = sorted(sum(map(_success, recs)) / len(recs) for recs in records_by_config.values())
    worst = max(1, math.ceil(0.1 * len(per_config)))
    episodes = [r for recs in records_by_config.values() for r in recs]
    n = len(episodes)
    return {
        "success": sum(map(_success, episodes)) / n,
        "worst10": sum(per_config[:worst]) / worst,
        "reach": sum(bool(r["reached"]) for r in episodes) / n,
        "collisions": sum(r["wall_collisions"] + r["pedestrian_collisions"] for r in episodes) / n,
        "perfscore": sum(float(r["perfscore"]) for r in episodes) / n,
        "episodes": n,
        "configs": len(per_config),
    }


def ceiling_metrics(ceilings_by_config: Mapping[str, Sequence[Any]]) -> dict[str, float]:
    """The ceiling of a set (`marl_evo.oracle.EpisodeCeiling` per episode, by config) in the figures of
    `set_metrics`: the certified solvable share over the episodes and on the worst tenth of configs, and
    the proven upper bound."""
    per_config = sorted(sum(c.solvable is True for c in cs) / len(cs) for cs in ceilings_by_config.values())
    worst = max(1, math.ceil(0.1 * len(per_config)))
    episodes = [c for cs in ceilings_by_config.values() for c in cs]
    n = len(episodes)
    return {"success": sum(c.solvable is True for c in episodes) / n, "worst10": sum(per_config[:worst]) / worst,
            "proven": sum(c.solvable is not False for c in episodes) / n, "episodes": n}


BOUNDS = {"success": (0.0, 1.0), "worst10": (0.0, 1.0), "reach": (0.0, 1.0), "collisions": (0.0, math.inf)}
"""Where a figure can lie: a t interval over few seeds is clipped to it."""


def _over_seeds(values: Sequence[float], metric: str = "") -> dict[str, Any]:
    m, low, high = mean_interval(values)
    lo, hi = BOUNDS.get(metric, (-math.inf, math.inf))
    return {"mean": m, "low": max(low, lo), "high": min(high, hi), "per_seed": list(values)}


def build_report(study: Any, runs: Mapping[str, Any], trained: Mapping[str, Any], candidates: Mapping[str, Any],
                 validation: Mapping[str, Any], chosen: Mapping[str, str], test: Mapping[str, Any],
                 baselines: Mapping[str, str], validation_set: Any, test_sets: Sequence[Any],
                 ceilings: Mapping[str, Mapping[str, Sequence[Any]]] | None = None) -> dict[str, Any]:
    """Plain data of the whole study (what `write_report` writes); ``ceilings``: per test set and config,
    the ceiling of every episode (`marl_evo.oracle`)."""
    set_names = [s.name for s in test_sets]
    run_data: dict[str, Any] = {}
    for key in runs:
        curve = []
        for it, steps, _path in candidates[key]:
            curve.append([int(steps), set_metrics(validation[f"{key}@{it}"]["validation"])["success"], int(it)])
        info = dict(trained.get(key, {}))
        info["curve"] = curve
        info["chosen_iteration"] = int(chosen[key].rsplit("@", 1)[1])
        method = study.method(key.split("/")[0])
        info["test"] = {s: set_metrics(test[chosen[key]][s]) for s in set_names}
        for mode in method.modes[1:]:
            info[f"test {mode}"] = {s: set_metrics(test[method.test_key(chosen[key], mode)][s]) for s in set_names}
        run_data[key] = info
    methods: dict[str, Any] = {}
    for m in study.methods:
        keys = [f"{m.name}/seed{s}" for s in study.seeds]
        for i, mode in enumerate(m.modes):
            field = "test" if i == 0 else f"test {mode}"
            methods[m.row(mode)] = {
                s: {metric: _over_seeds([run_data[k][field][s][metric] for k in keys], metric) for metric, _ in METRICS}
                for s in set_names
            }
    base = {label: {s: set_metrics(test[f"baseline:{label}"][s]) for s in set_names}
            for label in (b.split("baseline:", 1)[-1] for b in baselines)}
    return {
        "study": {
            "name": study.name, "source": study.source, "training": str(study.training),
            "methods": [{"name": m.name, "curriculum": str(m.curriculum), "goal": m.goal, "evaluate": list(m.modes)}
                        for m in study.methods],
            "seeds": list(study.seeds), "total_steps": study.total_steps, "validate_every": study.validate_every,
            "sets": {"validation": {"configs": len(validation_set.configs), "episodes": len(validation_set.seeds)},
                     **{s.name: {"configs": len(s.configs), "episodes": len(s.seeds)} for s in test_sets}},
        },
        "runs": run_data,
        "methods": methods,
        "baselines": base,
        "ceilings": {} if ceilings is None else {name: ceiling_metrics(c) for name, c in ceilings.items()},
    }


def _cell(d: Mapping[str, Any], digits: int = 2) -> str:
    if d["low"] == d["high"]:
        return f"{d['mean']:.{digits}f}"
    return f"{d['mean']:.{digits}f} [{d['low']:.{digits}f}, {d['high']:.{digits}f}]"


def to_markdown(data: Mapping[str, Any], figure: str = "curves.png") -> str:
    """The report's tables (held-out sets, training budget) and the learning-curve figure."""
    st = data["study"]
    lines = [f"## Study `{st['name']}`: {len(st['methods'])} methods x {len(st['seeds'])} training seeds, "
             f"{st['total_steps']:,} environment steps each", ""]
    sets = st["sets"]
    lines.append(
        f"Validation: {sets['validation']['configs']} configs x {sets['validation']['episodes']} episodes (chooses "
        "each run's checkpoint). Test sets, never used to choose anything: "
        + "; ".join(f"{SET_TITLES.get(n, n)}: {v['configs']} configs x {v['episodes']} episodes"
                    for n, v in sets.items() if n != "validation") + ".")
    lines.append("Each method cell: mean over training seeds [95% t interval over seeds, clipped to the figure's "
                 "range]; baselines (not trained here): one policy, no interval. Run wall times: the run's last "
                 "uninterrupted part (a run resumed after a kill counts from its resume).")
    lines.append("")
    ceilings = data.get("ceilings") or {}
    for s in (n for n in sets if n != "validation"):
        ceil = ceilings.get(s)
        lines.append(f"### {SET_TITLES.get(s, s)}")
        lines.append("")
        if ceil is not None:
            lines.append(f"Ceiling of these episodes (docs/ceiling.md): {ceil['success']:.2f} solvable (certified; at "
                         f"most {ceil['proven']:.2f}), {ceil['worst10']:.2f} on the worst 10% of configs. Last column: "
                         "success as a fraction of the certified ceiling.")
            lines.append("")
        extra = " | of ceiling" if ceil is not None else ""
        lines.append("| method | " + " | ".join(title for _, title in METRICS) + extra + " |")
        lines.append("|---" * (len(METRICS) + 1 + (ceil is not None)) + "|")

        def share(value: float) -> str:
            return "" if ceil is None else (f" | {value / ceil['success']:.2f}" if ceil["success"] else " | -")

        for name, per_set in data["methods"].items():
            lines.append(f"| {name} | " + " | ".join(_cell(per_set[s][m]) for m, _ in METRICS)
                         + share(per_set[s]["success"]["mean"]) + " |")
        for label, per_set in data["baselines"].items():
            lines.append(f"| {spec_label(label, checkpoint=True)} (baseline) | "
                         + " | ".join(f"{per_set[s][m]:.2f}" for m, _ in METRICS) + share(per_set[s]["success"]) + " |")
        if ceil is not None:
            lines.append(f"| **ceiling** (solvable, certified) | {ceil['success']:.2f} | {ceil['worst10']:.2f} | - | - | -"
                         " | 1.00 |")
        lines.append("")
    lines.append("### Training runs")
    lines.append("")
    lines.append("| run | iterations | training steps | scoring steps | wall time | chosen checkpoint "
                 "(validation success) |")
    lines.append("|---|---|---|---|---|---|")
    for key, run in data["runs"].items():
        val = {it: v for _s, v, it in run["curve"]}
        wall = run.get("wall_s")
        lines.append(
            f"| {key} | {run.get('iterations', '')} | {run.get('training_steps', 0):,} | {run.get('scoring_steps', 0):,} | "
            f"{(f'{wall / 60:.1f} min') if wall is not None else ''} | {run['chosen_iteration']} "
            f"({val.get(run['chosen_iteration'], math.nan):.2f}) |")
    lines.append("")
    lines.append(f"![validation success against environment steps]({figure})")
    lines.append("")
    return "\n".join(lines)


def plot_curves(data: Mapping[str, Any], path: str | Path) -> Path:
    """Validation success against environment steps: per method the mean over seeds and the band of seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for m in data["study"]["methods"]:
        name = m["name"]
        curves = [data["runs"][f"{name}/seed{s}"]["curve"] for s in data["study"]["seeds"]]
        n = min(len(c) for c in curves)
        if n == 0:
            continue
        x = np.mean([[p[0] for p in c[:n]] for c in curves], axis=0)
        y = np.array([[p[1] for p in c[:n]] for c in curves])
        (line,) = ax.plot(x, y.mean(axis=0), marker="o", ms=3, label=name)
        ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.15, lw=0)
    ax.set_xlabel("environment steps (training + scoring)")
    ax.set_ylabel("validation collision-free success")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="mean over seeds, band: min-max", title_fontsize=8)
    ax.set_title(f"study {data['study']['name']}: learning curves")
    fig.tight_layout()
    return save_figure(fig, path)


def write_report(data: Mapping[str, Any], out: str | Path) -> dict[str, Path]:
    """``study.json``, ``curriculum.md`` and ``curves.png`` in ``out``."""

    out = Path(out)
    paths = {"json": out / "study.json", "markdown": out / "curriculum.md", "png": out / "curves.png"}
    paths["json"].write_text(json.dumps(json_safe(data), indent=1) + "\n")
    plot_curves(data, paths["png"])
    paths["markdown"].write_text(to_markdown(data, paths["png"].name))
    return paths
