"""`marl-evo bench`: the speed of every part, measured on this machine, printed as a table.

Each section is a module with ``rows(quick) -> [(name, value, unit), ...]``. Figures are medians
over repeats after a warm-up; compare ratios from one run, since shared machines are noisy.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterable

SECTIONS: dict[str, str] = {
    "maps": "marl_evo.bench.maps",
    "geometry": "marl_evo.bench.geometry",
    "simulation": "marl_evo.bench.simulation",
    "learning": "marl_evo.bench.learning",
    "evaluation": "marl_evo.bench.evaluation",
    "oracle": "marl_evo.bench.oracle",
    "load": "marl_evo.bench.load",
}

Row = tuple[str, float, str]


def median_time(fn: Callable[[], object], repeats: int = 5, number: int = 1) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` timings of ``number`` calls each."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    times.sort()
    return times[len(times) // 2]


def run(sections: Iterable[str] | None = None, quick: bool = False) -> list[tuple[str, str, float, str]]:
    """Rows (section, name, value, unit) of the named sections (default: all)."""
    names = list(SECTIONS) if sections is None else list(sections)
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown bench section(s) {unknown}; expected some of {list(SECTIONS)}")
    out = []
    for name in names:
        module = importlib.import_module(SECTIONS[name])
        for row_name, value, unit in module.rows(quick=quick):
            out.append((name, row_name, value, unit))
    return out


def format_table(rows: list[tuple[str, str, float, str]]) -> str:
    """A plain-text table, Markdown-compatible."""
    lines = ["| section | measurement | value | unit |", "| --- | --- | ---: | --- |"]
    for section, name, value, unit in rows:
        text = f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"
        lines.append(f"| {section} | {name} | {text} | {unit} |")
    return "\n".join(lines)
