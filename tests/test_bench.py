"""The simulation and learning benchmarks run and report every row (figures are not judged here)."""

from __future__ import annotations

import math

from marl_evo.bench import learning, simulation


def test_simulation_rows():
    rows = simulation.rows(quick=True)
    names = [name for name, _, _ in rows]
    assert any(n.startswith("scenario drawing, hardest") for n in names) and len(names) == len(set(names))
    assert all(value > 0 and math.isfinite(value) for _, value, _ in rows)


def test_learning_rows_put_the_environment_beside_the_learner():
    rows = {name: (value, unit) for name, value, unit in learning.rows(quick=True)}
    assert len(rows) == 5 and all(unit == "samples/s" and value > 0 for value, unit in rows.values())
    assert any("prefetched in a worker" in n for n in rows) and any("learner alone" in n for n in rows)
    assert sum("environment side alone" in n for n in rows) == 2
