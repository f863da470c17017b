"""Benchmark: map generation speed and wall counts.

``rows(quick)`` returns (name, value, unit) rows: maps per second for configs drawn from the
paper's training range (every map variable random in its range, a new seed per map) and for 9-room
maps (the other variables moderate), the milliseconds per 9-room map, and the mean number of wall
segments per map (what the simulator ray-casts against each step). Each figure is the median over
repeats, after a warm-up.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.maps import generate_map

MAP_VARIABLES = ("room_number", "room_size", "corridor_width", "convexity")


def training_configs(count: int, seed: int = 0) -> list[EnvConfig]:
    """``count`` configs with each map variable drawn uniformly in the paper's training range."""
    ranges = paper_ranges()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        out.append(ranges.sample(rng, MAP_VARIABLES))
    return out


def _timed(configs: list[EnvConfig], seed0: int) -> tuple[float, float]:
    """(seconds per map, mean walls per map) for one pass over the configs."""
    walls = 0
    start = time.perf_counter()
    for k, cfg in enumerate(configs):
        walls += len(generate_map(cfg, seed0 + k).walls)
    elapsed = time.perf_counter() - start
    return elapsed / len(configs), walls / len(configs)


def rows(quick: bool = False) -> list[tuple[str, float, str]]:
    per_repeat = 20 if quick else 200
    repeats = 3 if quick else 5
    training = training_configs(per_repeat, seed=1)
    nine = [paper_ranges().moderate().replace(room_number=9)] * per_repeat

    out: list[tuple[str, float, str]] = []
    for label, configs in (("training range", training), ("9 rooms", nine)):
        _timed(configs[: max(3, per_repeat // 10)], seed0=10_000)  # warm up
        runs = [_timed(configs, seed0=1000 * r) for r in range(repeats)]
        per_map = statistics.median(t for t, _ in runs)
        walls = statistics.median(w for _, w in runs)
        out.append((f"generate, {label}", 1.0 / per_map, "maps/s"))
        out.append((f"generate, {label}", 1000.0 * per_map, "ms/map"))
        out.append((f"wall segments per map, {label}", walls, "segments"))
    return out


if __name__ == "__main__":  # pragma: no cover
    for name, value, unit in rows():
        print(f"{name:40s} {value:10.2f} {unit}")
