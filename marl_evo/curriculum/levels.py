"""Curriculum levels of each design variable, positions along its range, and hardness.

A variable's *steps* come from the ranges file (`VariableRange.steps`: each level, each integer, or 5
points of a continuous range), or ``n`` evenly spaced values when a curriculum's ``steps`` option
names the variable. The *order* in which a curriculum walks them is the file's (easiest to hardest:
the paper's reading) or, with ``level_order = "measured"``, by the mean PerfScore that the ranking's
sweep measured at each step (interpolated between sweep points; the highest first). A variable is
reordered only where its sweep is significantly out of the file's order (a point listed harder has a
95% interval wholly above that of a point listed easier), so that noise on a flat sweep (corridor
width, convexity for GA3C-CADRL) does not shuffle its steps.

A value's *position* is where it lies between the file's easiest (0) and hardest (1) end; *hardness*
of a config is the ranking-weighted mean position over the top-ranked variables, each turned so that
1 is the end that hurts the learner (a negative difference flips it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, VariableRanges
from marl_evo.curriculum.ranking import Ranking

__all__ = ["LEVEL_ORDERS", "hardness", "level_values", "position", "positions"]

LEVEL_ORDERS = ("paper", "measured")


def _steps(ranges: VariableRanges, name: str, steps: Mapping[str, int]) -> list[float | int]:
    r = ranges[name]
    return r.grid(int(steps[name])) if name in steps else r.steps()


def _fit_x(values: Sequence[float]) -> list[float]:
    """Sweep x positions with an infinite level one step after the largest finite one."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.sensitivity import fit_positions

    return fit_positions(values)


def _out_of_order(points: Sequence) -> bool:
    return any(points[j].low > points[i].high for i in range(len(points)) for j in range(i + 1, len(points)))


def level_values(
    ranges: VariableRanges,
    steps: Mapping[str, int] | None = None,
    order: str = "paper",
    ranking: Ranking | None = None,
    owner: str = "curriculum",
) -> dict[str, tuple[float | int, ...]]:
    """Per variable, its curriculum steps from the easiest to the hardest in the chosen order."""
    steps = dict(steps or {})
    out: dict[str, tuple[float | int, ...]] = {}
    for name in DESIGN_VARIABLES:
        values = _steps(ranges, name, steps)
        if order == "measured":
            pts = None if ranking is None else ranking.sweep(name)
            if not pts or len(pts) < 3:
                raise ValueError(f"{owner}.level_order = 'measured' needs a ranking with a sweep of {name} "
                                 "(a sensitivity JSON with its 5-point sweeps)")
            if _out_of_order(pts):
                x = _fit_x([p.value for p in pts])
                y = [p.perfscore for p in pts]
                ordered = sorted(zip(x, y))
                xs, ys = [a for a, _ in ordered], [b for _, b in ordered]
                vx = _fit_x([float(v) for v in values] + [p.value for p in pts])[: len(values)]
                lo, hi = min(xs), max(xs)
                if any(v < lo - 1e-9 or v > hi + 1e-9 for v in vx):
                    raise ValueError(f"{owner}.level_order = 'measured': the ranking's sweep of {name} covers "
                                     f"{lo:g}..{hi:g}, but the curriculum's steps reach {values}")
                score = np.interp(vx, xs, ys)
                rank = sorted(range(len(values)), key=lambda i: (-score[i], i))
                values = [values[i] for i in rank]
        elif order != "paper":
            raise ValueError(f"{owner}.level_order = {order!r}: expected one of {list(LEVEL_ORDERS)}")
        out[name] = tuple(values)
    return out


def position(ranges: VariableRanges, name: str, value: float) -> float:
    """Where ``value`` lies between the ranges file's easiest (0) and hardest (1) end of ``name``."""
    r = ranges[name]
    if r.levels is not None:
        levels = list(r.levels)
        hit = [i for i, lv in enumerate(levels) if lv == value or (math.isinf(lv) and math.isinf(value))]
        if hit:
            return hit[0] / (len(levels) - 1)
        finite = [lv for lv in levels if math.isfinite(lv)]
        return float(np.interp(value, finite, np.linspace(0, 1, len(levels))[: len(finite)]))
    span = r.hardest - r.easiest
    return float((value - r.easiest) / span) if span else 0.0


def positions(ranges: VariableRanges, values: Mapping[str, float]) -> dict[str, float]:
    return {n: position(ranges, n, values[n]) for n in DESIGN_VARIABLES if n in values}


def hardness(pos: Mapping[str, float], ranking: Ranking | None, top: int = len(DESIGN_VARIABLES)) -> float:
    """The ranking-weighted mean of the positions of the ``top`` most hurtful variables, each turned so
    that 1 is the end that hurts (equal weights over every variable without a ranking)."""
    if ranking is None:
        names = [n for n in DESIGN_VARIABLES if n in pos]
        return float(np.mean([pos[n] for n in names])) if names else 0.0
    weights = ranking.weights()
    names = list(ranking.order[:top])
    total = sum(weights[n] for n in names)
    if total <= 0:
        return float(np.mean([pos[n] for n in names]))
    turned = {n: (pos[n] if ranking.direction(n) > 0 else 1.0 - pos[n]) for n in names}
    return float(sum(weights[n] * turned[n] for n in names) / total)
