"""Policy-vs-policy matrix: robot policies (rows) against pedestrian controllers (columns).

Every cell evaluates one robot policy among pedestrians all driven by one controller: the scripted
walkers ("static", "linear", "circle", "random_walk"), a reactive classical model ("social_force"),
a learned policy (e.g. "ga3c-cadrl:PREFIX", each pedestrian walking to a goal of its own), or "mix":
the config's own scripted mix. All cells share the config and the seeds (episode k: seed + k, map
k mod M), collisions are counted as events and episodes go on to the goal or the time limit. Cells
hold the full summary of `marl_evo.evaluation.rollout.summarize` (success, collisions, PerfScore and
the rest, with 95% intervals). Pedestrians driven by a goal-seeking controller (a policy, the social
force model) stop once they reach their goal, as every goal-driven agent does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.evaluation.plan import EvalPoint, Protocol, check_points, run_plan
from marl_evo.evaluation.report import save_figure, write_report_files
from marl_evo.evaluation.rollout import summarize
from marl_evo.oracle import ReactivePedestrians, summarize_ceilings
from marl_evo.oracle.store import kept_ceilings
from marl_evo.plain_json import json_safe
from marl_evo.policies.registry import spec_label
from marl_evo.world.scenario import SCRIPTED_WALKERS

__all__ = ["MIX", "MatrixResult", "label", "run_matrix", "write_report"]

MIX = "mix"
"""Column name for the config's own scripted pedestrian mix."""


def label(spec: str | None) -> str:
    """A short name for a policy spec (`spec_label`), or the mixed-crowd column's name for None."""
    return MIX if spec is None else spec_label(spec)


@dataclass(frozen=True)
class MatrixResult:
    """Cells [robot][pedestrians] as summaries (see `summarize`)."""

    robots: tuple[str, ...]
    pedestrians: tuple[str | None, ...]
    config: Mapping[str, Any]
    protocol: Protocol
    cells: tuple[tuple[Mapping[str, Any], ...], ...]
    ceilings: tuple[Mapping[str, Any] | None, ...] = ()
    """Per column, the ceiling of its episodes (`marl_evo.oracle.summarize_ceilings`); None where the
    pedestrians may react to the robot (no ceiling exists); empty for a matrix made without them."""

    def cell(self, robot: str, pedestrians: str | None) -> Mapping[str, Any]:
        return self.cells[self.robots.index(robot)][self.pedestrians.index(pedestrians)]

    def table(self, metric: str, field: str = "rate") -> np.ndarray:
        """[robots, pedestrians] array of one metric's field (e.g. ("success", "rate"), ("perfscore", "mean"))."""
        return np.array([[float(c[metric][field]) for c in row] for row in self.cells])

    def to_dict(self) -> dict[str, Any]:
        return {
            "robots": list(self.robots),
            "pedestrians": list(self.pedestrians),
            "labels": {"robots": [label(r) for r in self.robots], "pedestrians": [label(p) for p in self.pedestrians]},
            "config": json_safe(dict(self.config)),
            "protocol": self.protocol.to_dict(),
            "cells": [[json_safe(dict(c)) for c in row] for row in self.cells],
            "ceilings": [None if c is None else json_safe(dict(c)) for c in self.ceilings],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MatrixResult:
        config = dict(data["config"])
        if config.get("convexity") == "inf":
            config["convexity"] = math.inf
        return cls(
            robots=tuple(data["robots"]), pedestrians=tuple(data["pedestrians"]), config=config,
            protocol=Protocol.from_dict(data["protocol"]),
            cells=tuple(tuple(dict(c) for c in row) for row in data["cells"]),
            ceilings=tuple(None if c is None else dict(c) for c in data.get("ceilings", ())),
        )


def _column(spec: str) -> str | None:
    return None if spec == MIX else spec


def run_matrix(
    robots: Sequence[str],
    pedestrians: Sequence[str],
    config: EnvConfig | None = None,
    protocol: Protocol | None = None,
    *,
    executor: str = "local",
    workers: int | None = 0,
    address: str | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
    ceiling: bool = True,
) -> MatrixResult:
    """Evaluate every robot spec against every pedestrian spec ("mix": the config's scripted mix).
    Bad specs raise ValueError before any episode runs. ``ceiling``: also the ceiling of each column of
    scripted walkers (`marl_evo.oracle`), kept in the ceiling cache."""
    if not robots:
        raise ValueError("matrix: no robot policies given")
    if not pedestrians:
        raise ValueError("matrix: no pedestrian controllers given")
    config = paper_ranges().moderate() if config is None else config
    protocol = Protocol(episodes=50, maps=50) if protocol is None else protocol
    columns = [_column(p) for p in pedestrians]
    points = [
        EvalPoint(f"{i}:{j}", config, robot, ped)
        for i, robot in enumerate(robots) for j, ped in enumerate(columns)
    ]
    check_points(points)
    records = run_plan(points, protocol, executor=executor, workers=workers, address=address, out_dir=out_dir,
                       progress=progress, desc="matrix")
    cells = tuple(
        tuple(summarize(records[f"{i}:{j}"]) for j in range(len(columns))) for i in range(len(robots))
    )
    ceilings = tuple(_column_ceiling(config, protocol, col) for col in columns) if ceiling else ()
    return MatrixResult(tuple(robots), tuple(columns), config.to_dict(), protocol, cells, ceilings)


def _column_ceiling(config: EnvConfig, protocol: Protocol, column: str | None) -> Mapping[str, Any] | None:
    """The ceiling of a column's episodes; None for pedestrians that may react to the robot."""
    if column is not None and column not in SCRIPTED_WALKERS:
        return None
    seeds = list(range(protocol.seed, protocol.seed + protocol.episodes))
    try:
        return summarize_ceilings(kept_ceilings(config, seeds, maps=protocol.maps, map_pool=protocol.map_pool,
                                                pedestrian_controller=column))
    except ReactivePedestrians:
        return None


# ------------------------------------------------------------------------------------------ reports
def to_markdown(result: MatrixResult) -> str:
    p = result.protocol
    rows = [label(r) for r in result.robots]
    cols = [label(c) for c in result.pedestrians]
    cfg = result.config
    lines = [
        "# Policy matrix: robot policies x pedestrian controllers",
        "",
        (
            f"{p.episodes} episodes per cell (seeds {p.seed}..{p.seed + p.episodes - 1}, map k mod {p.maps}) on "
            f"{cfg['map_family']} maps with room_number {cfg['room_number']}, {cfg['pedestrian_number']} "
            f"pedestrians at {cfg['pedestrian_speed']} m/s; collisions counted as events, episodes go on to the "
            f"goal or {cfg['time_limit']:g} s. Success = goal reached without any collision (95% Wilson "
            "interval); means with 95% t intervals."
        ),
        "",
    ]
    robots_full = {label(r): r for r in result.robots}
    if any(k != v for k, v in robots_full.items()):
        lines += ["Robots: " + "; ".join(f"`{k}` = `{v}`" for k, v in robots_full.items()), ""]

    def block(title: str, fmt) -> None:
        lines.extend([f"## {title}", "", "| robot \\ pedestrians | " + " | ".join(cols) + " |",
                      "| --- |" + " ---: |" * len(cols)])
        for name, row in zip(rows, result.cells):
            lines.append(f"| {name} | " + " | ".join(fmt(c) for c in row) + " |")
        lines.append("")

    def rate(metric):
        return lambda c: f"{100 * c[metric]['rate']:.0f}% [{100 * c[metric]['low']:.0f}-{100 * c[metric]['high']:.0f}]"

    def mean(metric, digits=2, floor=None):  # floor: a count's interval is cut at 0 (stored ones may reach below)
        def text(c):
            low = c[metric]["low"] if floor is None else max(floor, c[metric]["low"])
            return f"{c[metric]['mean']:.{digits}f} [{low:.{digits}f}, {c[metric]['high']:.{digits}f}]"
        return text

    block("Success (goal, no collision)", rate("success"))
    if result.ceilings:
        ceil = [None if c is None else c["certified"] for c in result.ceilings]
        lines.insert(len(lines) - 1, "| **ceiling** (solvable, certified) | " + " | ".join(
            "no ceiling (reactive)" if c is None else f"{100 * c['rate']:.0f}% [{100 * c['low']:.0f}-{100 * c['high']:.0f}]"
            for c in ceil) + " |")
        lines.extend(["## Success as a fraction of the ceiling", "",
                      "The success rate over the share of the same episodes a holonomic robot that knows the "
                      "pedestrians' future solves (docs/ceiling.md); none where the pedestrians react.", "",
                      "| robot \\ pedestrians | " + " | ".join(cols) + " |", "| --- |" + " ---: |" * len(cols)])
        for name, row in zip(rows, result.cells):
            lines.append(f"| {name} | " + " | ".join(
                "-" if c is None or not c["rate"] else f"{r['success']['rate'] / c['rate']:.2f}"
                for r, c in zip(row, ceil)) + " |")
        lines.append("")
    block("Goal reached", rate("reached"))
    block("Collisions per episode (walls + pedestrians)", mean("collisions_per_episode", floor=0.0))
    block("Pedestrian collisions per episode", mean("pedestrian_collisions_per_episode", floor=0.0))
    block("Wall collisions per episode", mean("wall_collisions_per_episode", floor=0.0))
    block("Episode PerfScore (sum of the step PerfScores over the episode)", mean("perfscore"))
    return "\n".join(lines)


def plot(result: MatrixResult, path: str | Path) -> Path:
    """Heat maps of success, collisions per episode and PerfScore, each cell annotated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [label(r) for r in result.robots]
    cols = [label(c) for c in result.pedestrians]
    panels = [
        ("collision-free success", result.table("success", "rate"), "RdYlGn", "{:.0%}"),
        ("collisions / episode", result.table("collisions_per_episode", "mean"), "Reds", "{:.2f}"),
        ("episode PerfScore", result.table("perfscore", "mean"), "RdYlGn", "{:.2f}"),
    ]
    fig, axes = plt.subplots(3, 1, figsize=(2.5 + 1.0 * len(cols), 3 * (1.1 + 0.45 * len(rows))), squeeze=False)
    from matplotlib.ticker import PercentFormatter

    for ax, (title, data, cmap, fmt) in zip(axes[:, 0], panels):
        limits = {"collision-free success": (0.0, 1.0), "collisions / episode": (0.0, None)}.get(title, (None, None))
        im = ax.imshow(data, cmap=cmap, aspect="auto", vmin=limits[0], vmax=limits[1])
        ax.set_xticks(range(len(cols)))
        ax.set_xticklabels(cols, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(rows)))
        ax.set_yticklabels(rows, fontsize=8)
        ax.set_title(title, fontsize=9)
        lo, hi = im.norm.vmin, im.norm.vmax  # the colour scale's own limits
        for i in range(data.shape[0]):
            for j in range(data.shape[1]):
                v = data[i, j]
                shade = (v - lo) / (hi - lo) if hi > lo else 0.5
                dark = shade > 0.75 if cmap == "Reds" else (shade < 0.2 or shade > 0.8)
                ax.text(j, i, fmt.format(v), ha="center", va="center", fontsize=7, color="white" if dark else "black")
        bar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        if title == "collision-free success":  # the cells are in percent: so is the bar, over the whole 0-100%
            bar.ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    fig.suptitle("robot policy (rows) x pedestrian controller (columns)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def write_report(result: MatrixResult, out_dir: str | Path, name: str = "matrix") -> dict[str, Path]:
    """Write NAME.json, NAME.md and NAME.png into ``out_dir``; returns their paths."""
    text = json.dumps(result.to_dict(), indent=1)
    return write_report_files(out_dir, name, text, to_markdown(result), lambda png: plot(result, png))
