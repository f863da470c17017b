"""The sensitivity ranking a curriculum follows: which variables hurt the learner most, and how.

A `Ranking` holds, per design variable, the signed difference PerfScore(easiest) - PerfScore(hardest)
(positive when the listed hard end is harder; the order is by its size, as in the paper's table) and,
when measured, the sweep of mean PerfScore over the variable's range (for the "measured" level
order). It comes from a sensitivity JSON written by `marl-evo sensitivity` (`ranking_from_file`), the
paper's table (`paper_ranking`), a callable, or `measure_ranking`, which runs the paper's protocol
through a curriculum's scorer (others moderate, each variable at its two ends, optionally a sweep).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, VariableRanges

__all__ = ["Ranking", "SweepPoint", "as_ranking", "measure_ranking", "paper_ranking", "ranking_from_file"]


@dataclass(frozen=True)
class SweepPoint:
    """Mean episode PerfScore at one value of a variable (the others moderate), with its 95% interval."""

    value: float
    perfscore: float
    low: float
    high: float


@dataclass(frozen=True)
class Ranking:
    """Signed differences per variable, the most hurtful first, and optional sweeps."""

    differences: tuple[tuple[str, float], ...]
    sweeps: tuple[tuple[str, tuple[SweepPoint, ...]], ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        names = [n for n, _ in self.differences]
        if sorted(names) != sorted(DESIGN_VARIABLES):
            raise ValueError(f"ranking ({self.source or 'given'}) ranks the variables {names}; expected the ranges "
                             f"file's {list(DESIGN_VARIABLES)}")
        order = sorted(self.differences, key=lambda nd: (-abs(nd[1]), DESIGN_VARIABLES.index(nd[0])))
        object.__setattr__(self, "differences", tuple((n, float(d)) for n, d in order))

    @property
    def order(self) -> tuple[str, ...]:
        """The variables, the most hurtful first."""
        return tuple(n for n, _ in self.differences)

    def difference(self, name: str) -> float:
        return dict(self.differences)[name]

    def weights(self) -> dict[str, float]:
        """|difference| per variable, scaled so that the largest is 1 (all 1 if every difference is 0)."""
        top = max(abs(d) for _, d in self.differences)
        return {n: (abs(d) / top if top > 0 else 1.0) for n, d in self.differences}

    def direction(self, name: str) -> int:
        """+1 when the listed hard end hurts the learner (or no effect was measured), -1 when it helps."""
        return -1 if self.difference(name) < 0 else 1

    def sweep(self, name: str) -> tuple[SweepPoint, ...] | None:
        return dict(self.sweeps).get(name)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (an infinite sweep value as the string "inf")."""
        return {
            "differences": [[n, d] for n, d in self.differences],
            "sweeps": {n: [[_out(p.value), p.perfscore, p.low, p.high] for p in pts] for n, pts in self.sweeps},
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Ranking:
        sweeps = tuple((n, tuple(SweepPoint(_in(v), float(m), float(lo), float(hi)) for v, m, lo, hi in pts))
                       for n, pts in dict(data.get("sweeps", {})).items())
        return cls(tuple((str(n), float(d)) for n, d in data["differences"]), sweeps, str(data.get("source", "")))


def _out(v: float) -> float | str:
    return "inf" if math.isinf(v) else float(v)


def _in(v: Any) -> float:
    return math.inf if v == "inf" else float(v)


def paper_ranking() -> Ranking:
    """The paper's table for the published GA3C-CADRL (differences only, no sweeps)."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.sensitivity import PAPER_RANKING

    return Ranking(tuple(PAPER_RANKING.items()), source="paper")


def ranking_from_file(path: str | Path, ranges: VariableRanges) -> Ranking:
    """A ranking from a sensitivity JSON of `marl-evo sensitivity`. It must rank the ranges file's
    seven variables over the same ranges; a missing or foreign file raises a ValueError naming it."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.sensitivity import SensitivityResult

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"ranking = {str(path)!r}: file not found; expected a sensitivity JSON written by "
                         "`marl-evo sensitivity`")
    try:
        result = SensitivityResult.from_dict(json.loads(path.read_text(encoding="utf-8")))
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"ranking = {str(path)!r}: not a sensitivity JSON ({type(exc).__name__}: {exc})") from None
    names = [v.name for v in result.variables]
    if sorted(names) != sorted(DESIGN_VARIABLES):
        raise ValueError(f"ranking = {str(path)!r}: the file ranks the variables {names}; expected the ranges "
                         f"file's {list(DESIGN_VARIABLES)}")
    for v in result.variables:
        r = ranges[v.name]
        if (v.easiest.value, v.hardest.value) != (float(r.easiest), float(r.hardest)):
            raise ValueError(
                f"ranking = {str(path)!r}: {v.name} was measured from {v.easiest.value:g} to {v.hardest.value:g}, "
                f"but the ranges file's range is {r.easiest:g} to {r.hardest:g}: the ranking is for other variables"
            )
    sweeps = tuple(
        (v.name, tuple(SweepPoint(p.value, p.perfscore, p.perfscore_low, p.perfscore_high) for p in v.sweep))
        for v in result.variables if v.sweep
    )
    return Ranking(tuple((v.name, v.difference) for v in result.variables), sweeps, source=str(path))


def as_ranking(value: Any) -> Ranking:
    """A Ranking from what a ranking callable may return: a Ranking, a sensitivity result (or its
    dict), or a mapping variable -> signed difference."""
    if isinstance(value, Ranking):
        return value
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.sensitivity import SensitivityResult

    if isinstance(value, Mapping) and "variables" in value:
        value = SensitivityResult.from_dict(value)
    if isinstance(value, SensitivityResult):
        sweeps = tuple((v.name, tuple(SweepPoint(p.value, p.perfscore, p.perfscore_low, p.perfscore_high)
                                      for p in v.sweep)) for v in value.variables if v.sweep)
        return Ranking(tuple((v.name, v.difference) for v in value.variables), sweeps, source=value.policy)
    if isinstance(value, Mapping):
        return Ranking(tuple((str(k), float(v)) for k, v in value.items()), source="callable")
    raise TypeError(f"a ranking callable returned {type(value).__name__}; expected a Ranking, a sensitivity "
                    "result or a mapping variable -> difference")


def _sweep_values(ranges: VariableRanges, name: str, sweep: int) -> list[float | int]:
    r = ranges[name]
    values = r.grid(sweep) if sweep >= 2 else [r.easiest, r.hardest]
    return [r.easiest, *values[1:-1], r.hardest]


def measure_ranking(
    ranges: VariableRanges,
    score: Callable[[Sequence[EnvConfig], int], list[list[Any]]],
    episodes: int,
    sweep: int = 0,
) -> Ranking:
    """The paper's protocol through ``score(configs, episodes)`` (every config on the same seeds): others
    moderate, each variable at its easiest and hardest (and on a ``sweep``-point grid if >= 3)."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.rollout import mean_interval

    moderate = ranges.moderate()
    configs: list[EnvConfig] = []
    index: dict[tuple, int] = {}
    plan: dict[str, list[tuple[float, int]]] = {}
    for name in DESIGN_VARIABLES:
        plan[name] = []
        for value in _sweep_values(ranges, name, sweep):
            config = moderate.replace(**{name: value})
            key = tuple(sorted(config.variables().items()))
            if key not in index:
                index[key] = len(configs)
                configs.append(config)
            plan[name].append((float(value), index[key]))
    results = score(configs, episodes)
    scores = [np.array([o.perfscore for o in per]) for per in results]
    differences, sweeps = [], []
    for name, pairs in plan.items():
        easy, hard = scores[pairs[0][1]], scores[pairs[-1][1]]
        differences.append((name, float(np.mean(easy - hard))))
        if len(pairs) >= 3:
            pts = []
            for value, i in pairs:
                m, lo, hi = mean_interval(scores[i])
                pts.append(SweepPoint(value, m, lo, hi))
            sweeps.append((name, tuple(pts)))
    return Ranking(tuple(differences), tuple(sweeps), source=f"measured ({episodes} episodes per point)")
