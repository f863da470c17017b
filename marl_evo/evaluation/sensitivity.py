"""The paper's sensitivity ranking ("Performance Evaluation") and its 5-point linearity check.

For each of the seven design variables: hold the others at their moderate level (`VariableRanges`),
evaluate the mean episode PerfScore at the variable's easiest and hardest value over M maps x E
episodes (the paper: 500 maps and 5000 "iterations", read as episodes; episode k runs on map k mod M),
and rank the variables by ``|PerfScore(easiest) - PerfScore(hardest)|``, the paper's "Difference
Between Min and Max". A sweep over ``sweep`` evenly spaced values of each variable (the paper: 5)
gets a least-squares line (slope, intercept, R^2), the paper's fitted-lines figure. Every point uses
the same seeds (common random numbers), and the difference's 95% interval is paired by seed.

Episodes end at the first collision by default (``end_on_collision=True``), as in training: an episode
then scores +1 for the goal, -0.25 for a wall collision, the pedestrian term while closing in, so its
PerfScore lies in about [-1.3, 1], the scale of the paper's table and of its 0.75 curriculum gate.
``end_on_collision=False`` runs every episode to the goal or the time limit and counts every
collision (the evaluation suites' reading), which gives PerfScores tens of points below zero for a
policy that keeps pushing into walls.

The sweep contains the two ends, and every variable's middle value is the shared moderate config, so
7 variables x 5 values need 29 distinct points; each is evaluated once. The result is a frozen
`SensitivityResult` with ``to_dict`` / ``from_dict`` (the curriculum reads its ranking) and writers for
JSON, Markdown and a PNG figure (matplotlib, imported only when drawing).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, VariableRanges, paper_ranges
from marl_evo.evaluation.plan import EvalPoint, Protocol, check_points, run_plan
from marl_evo.evaluation.report import save_figure, write_report_files
from marl_evo.evaluation.rollout import EpisodeRecord, mean_interval, wilson_interval
from marl_evo.plain_json import json_restore, json_safe
from marl_evo.policies.registry import spec_label

__all__ = [
    "PAPER_RANKING",
    "PROTOCOLS",
    "LevelResult",
    "LinearFit",
    "SensitivityResult",
    "VariableResult",
    "linear_fit",
    "run_sensitivity",
    "sensitivity_points",
    "write_report",
]

PAPER_RANKING: dict[str, float] = {
    "room_number": 0.6093,
    "pedestrian_policy": 0.2759,
    "pedestrian_number": 0.2166,
    "pedestrian_speed": 0.1753,
    "room_size": 0.0509,
    "corridor_width": 0.0074,
    "convexity": 0.0064,
}
"""The paper's ranking table for the published GA3C-CADRL (|PerfScore(min) - PerfScore(max)|)."""

PROTOCOLS: dict[str, dict[str, int]] = {
    "small": {"maps": 10, "episodes": 50},
    "paper": {"maps": 500, "episodes": 5000},
}
"""Named sizes: maps M and episodes E per point."""


# ------------------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class LevelResult:
    """The evaluation of one value of one variable (the others moderate)."""

    value: float
    perfscore: float
    perfscore_low: float
    perfscore_high: float
    success: float
    success_low: float
    success_high: float
    reached: float
    collisions: float
    episodes: int

    @classmethod
    def from_records(cls, value: float, records: Sequence[EpisodeRecord]) -> LevelResult:
        m, low, high = mean_interval([r.perfscore for r in records])
        k, n = sum(r.success for r in records), len(records)
        s_low, s_high = wilson_interval(k, n)
        return cls(
            value=float(value), perfscore=m, perfscore_low=low, perfscore_high=high,
            success=k / n, success_low=s_low, success_high=s_high,
            reached=sum(r.reached for r in records) / n,
            collisions=float(np.mean([r.collisions for r in records])), episodes=n,
        )


@dataclass(frozen=True)
class LinearFit:
    """Least-squares line ``perfscore = slope * x + intercept`` and its R^2 over the points ``x``."""

    slope: float
    intercept: float
    r2: float
    x: tuple[float, ...] = ()

    def predict(self, x: float) -> float:
        return self.slope * x + self.intercept


def linear_fit(x: Sequence[float], y: Sequence[float]) -> LinearFit:
    """Ordinary least squares of y on x (at least two distinct x). R^2 = 1 - SS_res / SS_tot; a flat y
    that the line fits exactly has R^2 = 1."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if xa.shape != ya.shape or xa.ndim != 1 or len(xa) < 2:
        raise ValueError(f"linear_fit needs two equally long lists of at least 2 numbers, got {xa.shape} and {ya.shape}")
    if not (np.isfinite(xa).all() and np.isfinite(ya).all()):
        raise ValueError("linear_fit: x and y must be finite")
    xm, ym = xa.mean(), ya.mean()
    sxx = float(((xa - xm) ** 2).sum())
    if sxx == 0.0:
        raise ValueError("linear_fit: x needs at least two distinct values")
    slope = float(((xa - xm) * (ya - ym)).sum() / sxx)
    intercept = float(ym - slope * xm)
    ss_res = float(((ya - (slope * xa + intercept)) ** 2).sum())
    ss_tot = float(((ya - ym) ** 2).sum())
    r2 = 1.0 if ss_tot == 0.0 else 1.0 - ss_res / ss_tot
    return LinearFit(slope, intercept, r2, tuple(float(v) for v in xa))


def fit_positions(values: Sequence[float]) -> list[float]:
    """The x used for fitting: each value, with an infinite level (convexity inf) placed one step after
    the largest finite one."""
    finite = [v for v in values if math.isfinite(v)]
    top = max(finite) if finite else 0.0
    return [float(v) if math.isfinite(v) else top + 1.0 for v in values]


@dataclass(frozen=True)
class VariableResult:
    """One variable: its two ends, the signed and absolute difference, the sweep and its line."""

    name: str
    easiest: LevelResult
    hardest: LevelResult
    difference: float
    """PerfScore(easiest) - PerfScore(hardest); positive when the hard end is harder."""
    difference_low: float
    difference_high: float
    sweep: tuple[LevelResult, ...] = ()
    fit: LinearFit | None = None

    @property
    def abs_difference(self) -> float:
        return abs(self.difference)


@dataclass(frozen=True)
class SensitivityResult:
    """The sensitivity evaluation of one policy (see the module docstring)."""

    policy: str
    pedestrians: str | None
    protocol: Protocol
    moderate: Mapping[str, Any]
    variables: tuple[VariableResult, ...]
    ranges: Mapping[str, Any] = field(default_factory=dict)

    @property
    def ranking(self) -> list[tuple[str, float]]:
        """(variable, |difference|), the largest first (ties in the paper's variable order)."""
        order = sorted(self.variables, key=lambda v: -v.abs_difference)
        return [(v.name, v.abs_difference) for v in order]

    def __getitem__(self, name: str) -> VariableResult:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["protocol"] = self.protocol.to_dict()
        out["moderate"] = dict(self.moderate)
        out["ranges"] = dict(self.ranges)
        out["ranking"] = [{"variable": n, "difference": d} for n, d in self.ranking]
        return json_safe(out)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SensitivityResult:
        d = json_restore(dict(data))

        def level(x: Mapping[str, Any]) -> LevelResult:
            return LevelResult(**x)

        variables = []
        for v in d["variables"]:
            fit = None if v.get("fit") is None else LinearFit(**dict(v["fit"], x=tuple(v["fit"]["x"])))
            variables.append(VariableResult(
                name=v["name"], easiest=level(v["easiest"]), hardest=level(v["hardest"]),
                difference=v["difference"], difference_low=v["difference_low"], difference_high=v["difference_high"],
                sweep=tuple(level(x) for x in v.get("sweep", ())), fit=fit,
            ))
        return cls(
            policy=d["policy"], pedestrians=d.get("pedestrians"), protocol=Protocol.from_dict(d["protocol"]),
            moderate=d["moderate"], variables=tuple(variables), ranges=d.get("ranges", {}),
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_json(cls, text: str) -> SensitivityResult:
        return cls.from_dict(json.loads(text))




# ----------------------------------------------------------------------------------------- the plan
def _check_variables(variables: Sequence[str] | None) -> list[str]:
    if variables is None:
        return list(DESIGN_VARIABLES)
    names = list(variables)
    bad = [n for n in names if n not in DESIGN_VARIABLES]
    if bad:
        raise ValueError(f"unknown design variable(s) {bad}; expected some of {list(DESIGN_VARIABLES)}")
    if not names:
        raise ValueError(f"no design variables to evaluate; expected some of {list(DESIGN_VARIABLES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"design variables repeated: {names}")
    return [n for n in DESIGN_VARIABLES if n in names]


def _levels(ranges: VariableRanges, name: str, sweep: int) -> list[float | int]:
    r = ranges[name]
    values = r.grid(sweep) if sweep >= 2 else [r.easiest, r.hardest]
    if values[0] != r.easiest or values[-1] != r.hardest:  # the grid must hold the two ends
        values = [r.easiest, *values[1:-1], r.hardest]
    return values


def sensitivity_points(
    policy: str,
    ranges: VariableRanges | None = None,
    variables: Sequence[str] | None = None,
    sweep: int = 5,
    pedestrians: str | None = None,
) -> tuple[list[EvalPoint], dict[str, list[tuple[float, str]]]]:
    """(points, levels): the distinct configs to evaluate and, per variable, its (value, point key)
    pairs from the easiest to the hardest end. Configs equal to the moderate one share one point."""
    if isinstance(sweep, bool) or not isinstance(sweep, int) or sweep < 0 or sweep == 1:
        raise ValueError(f"sweep = {sweep!r}: expected 0 (ends only) or a number of values >= 2")
    ranges = paper_ranges() if ranges is None else ranges
    names = _check_variables(variables)
    moderate = ranges.moderate()
    points: dict[str, EvalPoint] = {}
    by_config: dict[str, str] = {}
    levels: dict[str, list[tuple[float, str]]] = {}

    def point_for(config: EnvConfig, key: str) -> str:
        canon = json.dumps(config.to_dict(), sort_keys=True, default=str)
        if canon not in by_config:
            by_config[canon] = key
            points[key] = EvalPoint(key, config, policy, pedestrians)
        return by_config[canon]

    point_for(moderate, "moderate")
    for name in names:
        levels[name] = []
        for value in _levels(ranges, name, sweep):
            key = point_for(moderate.replace(**{name: value}), f"{name}={value:g}")
            levels[name].append((float(value), key))
    return list(points.values()), levels


def run_sensitivity(
    policy: str,
    *,
    ranges: VariableRanges | None = None,
    variables: Sequence[str] | None = None,
    protocol: Protocol | None = None,
    sweep: int = 5,
    pedestrians: str | None = None,
    executor: str = "local",
    workers: int | None = 0,
    address: str | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
) -> SensitivityResult:
    """Evaluate ``policy`` (a spec for `marl_evo.policies.registry.load`) at every variable's ends and
    sweep, and rank the variables. Bad input (unknown variable, bad spec, corrupt checkpoint) raises
    ValueError before any episode runs. ``out_dir`` keeps finished chunks for resuming."""
    if protocol is None:
        protocol = Protocol(**PROTOCOLS["small"], end_on_collision=True)
    ranges = paper_ranges() if ranges is None else ranges
    points, levels = sensitivity_points(policy, ranges, variables, sweep, pedestrians)
    check_points(points)
    records = run_plan(points, protocol, executor=executor, workers=workers, address=address,
                       out_dir=out_dir, progress=progress, desc="sensitivity")
    results = []
    for name, pairs in levels.items():
        sweep_results = tuple(LevelResult.from_records(v, records[key]) for v, key in pairs)
        easy_key, hard_key = pairs[0][1], pairs[-1][1]
        diffs = [a.perfscore - b.perfscore for a, b in zip(records[easy_key], records[hard_key])]
        d, d_low, d_high = mean_interval(diffs)
        fit = None
        if len(pairs) >= 3:
            fit = linear_fit(fit_positions([v for v, _ in pairs]), [r.perfscore for r in sweep_results])
        results.append(VariableResult(
            name=name, easiest=sweep_results[0], hardest=sweep_results[-1], difference=d,
            difference_low=d_low, difference_high=d_high,
            sweep=sweep_results if len(pairs) >= 3 else (), fit=fit,
        ))
    return SensitivityResult(
        policy=policy, pedestrians=pedestrians, protocol=protocol, moderate=ranges.moderate().to_dict(),
        variables=tuple(results), ranges=ranges.to_dict()["ranges"],
    )


# ------------------------------------------------------------------------------------------ reports
def format_number(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.{digits}f}"


def _value(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:g}"


def to_markdown(result: SensitivityResult, paper: bool | None = None) -> str:
    """The ranking table (largest difference first), then every variable's sweep and fitted line.
    ``paper`` adds the paper's GA3C-CADRL column (default: when the policy is GA3C-CADRL)."""
    if paper is None:
        paper = result.policy.startswith("ga3c-cadrl:")
    p = result.protocol
    ends = "episodes end at the first collision" if p.end_on_collision else "collisions counted, episodes go on"
    lines = [
        f"# Sensitivity ranking: `{result.policy}`",
        "",
        (
            f"{p.episodes} episodes per point on {p.maps if p.maps else 'own'} maps (episode k on map k mod M), "
            f"seeds {p.seed}..{p.seed + p.episodes - 1} shared by every point; {ends}; pedestrians: "
            f"{result.pedestrians or 'the config mix'}. PerfScore = mean episode PerfScore with its 95% t "
            "interval; the difference's interval is paired by seed."
        ),
        "",
    ]
    head = "| rank | variable | easiest | hardest | PerfScore at easiest | PerfScore at hardest | difference [95%] | \\|difference\\| |"
    rule = "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    if paper:
        head += " paper (GA3C-CADRL) | paper rank |"
        rule += " ---: | ---: |"
    lines += [head, rule]
    paper_rank = {n: i + 1 for i, n in enumerate(PAPER_RANKING)}
    for rank, (name, absd) in enumerate(result.ranking, 1):
        v = result[name]
        row = (
            f"| {rank} | {name} | {_value(v.easiest.value)} | {_value(v.hardest.value)} | "
            f"{format_number(v.easiest.perfscore)} [{format_number(v.easiest.perfscore_low)}, {format_number(v.easiest.perfscore_high)}] | "
            f"{format_number(v.hardest.perfscore)} [{format_number(v.hardest.perfscore_low)}, {format_number(v.hardest.perfscore_high)}] | "
            f"{format_number(v.difference)} [{format_number(v.difference_low)}, {format_number(v.difference_high)}] | {format_number(absd)} |"
        )
        if paper:
            row += f" {PAPER_RANKING[name]:.4f} | {paper_rank[name]} |"
        lines.append(row)
    sweeps = [v for v in result.variables if v.sweep]
    if sweeps:
        lines += ["", "## Sweeps and fitted lines", "",
                  "| variable | values | PerfScore | success | slope | intercept | R^2 |",
                  "| --- | --- | --- | --- | ---: | ---: | ---: |"]
        for v in sweeps:
            vals = ", ".join(_value(x.value) for x in v.sweep)
            ps = ", ".join(format_number(x.perfscore) for x in v.sweep)
            sr = ", ".join(f"{100 * x.success:.0f}%" for x in v.sweep)
            f = v.fit
            lines.append(f"| {v.name} | {vals} | {ps} | {sr} | {format_number(f.slope, 4)} | {format_number(f.intercept)} | {format_number(f.r2)} |")
        if any(math.isinf(x.value) for v in sweeps for x in v.sweep):
            lines += ["", "An infinite level (convexity inf) is placed one step after the largest finite one for the fit."]
    return "\n".join(lines) + "\n"


LINE_MIN_R2 = 0.5
"""A sweep's fitted line is drawn only where it explains at least this share of the variance."""


def plot(result: SensitivityResult, path: str | Path) -> Path:
    """One panel per variable (the sweep with 95% intervals and, where it is near linear, its fitted
    line with the equation in the title) and a bar chart of the ranking with each difference's interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variables = list(result.variables)
    n = len(variables) + 1
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.2 * rows), squeeze=False)
    score_name = "paper PerfScore" if result.protocol.end_on_collision else "episode PerfScore"
    for ax, v in zip(axes.flat, variables):
        levels = list(v.sweep) or [v.easiest, v.hardest]
        x = fit_positions([lv.value for lv in levels])
        y = [lv.perfscore for lv in levels]
        err = [[lv.perfscore - lv.perfscore_low for lv in levels], [lv.perfscore_high - lv.perfscore for lv in levels]]
        ax.errorbar(x, y, yerr=np.nan_to_num(np.array(err)), fmt="o-", lw=0.6, capsize=3, color="tab:blue")
        title = v.name.replace("_", " ")
        if v.fit is not None and v.fit.r2 >= LINE_MIN_R2:
            xs = np.linspace(min(x), max(x), 20)
            ax.plot(xs, v.fit.slope * xs + v.fit.intercept, "-", color="tab:red", lw=1.2)
            title += f"\ny = {v.fit.slope:.3f}x {'+' if v.fit.intercept >= 0 else '-'} {abs(v.fit.intercept):.3f}, R² = {v.fit.r2:.2f}"
        elif v.fit is not None:  # a straight line through a non-monotone sweep would describe nothing
            title += f"\nnot linear (R² = {v.fit.r2:.2f}): no line drawn"
        ax.set_title(title, fontsize=9)
        ax.set_xticks(x)
        ax.set_xticklabels([_value(lv.value) for lv in levels], fontsize=8)
        ax.set_ylabel(score_name, fontsize=8)
        ax.grid(alpha=0.3)
    ax = axes.flat[len(variables)]
    names = [name for name, _ in result.ranking]
    ranked = [result[nm] for nm in names]
    rows_y = np.arange(len(names))[::-1]
    diffs = np.array([v.difference for v in ranked])
    spans = np.nan_to_num(np.array([[v.difference - v.difference_low for v in ranked],
                                    [v.difference_high - v.difference for v in ranked]]))
    ax.barh(rows_y, diffs, xerr=spans, capsize=3, color=["tab:orange" if v.difference_low > 0 or v.difference_high < 0
                                                         else "tab:gray" for v in ranked])
    ax.axvline(0.0, color="black", lw=0.6)
    ax.set_yticks(rows_y)
    ax.set_yticklabels([nm.replace("_", " ") for nm in names], fontsize=8)
    ax.set_title("easiest - hardest [95%], ranked by size\n(grey: the interval holds 0)", fontsize=9)
    for extra in list(axes.flat)[n:]:
        extra.axis("off")
    p = result.protocol
    fig.suptitle(f"{score_name} of {spec_label(result.policy, checkpoint=True)} per design variable (others moderate; {p.episodes} episodes "
                 f"on {p.maps} maps per point, 95% intervals)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def write_report(result: SensitivityResult, out_dir: str | Path, name: str = "sensitivity") -> dict[str, Path]:
    """Write NAME.json, NAME.md and NAME.png into ``out_dir``; returns their paths."""
    return write_report_files(out_dir, name, result.to_json(), to_markdown(result), lambda png: plot(result, png))
