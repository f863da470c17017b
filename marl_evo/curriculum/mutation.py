"""Genomes of the population curriculum and their mutation: a pure function of (rng, genome, ranking).

A genome is one position per design variable (`DESIGN_VARIABLES` order) between the ranges file's
easiest (0) and hardest (1) end: continuous for continuous variables, on the grid of its integers
or levels for a discrete one (room number, pedestrian number, convexity).

Mutation, weighted by the ranking (weights |difference| / largest, floored at ``floor`` so that no
variable is frozen): variable i changes with probability ``min(1, rate * w_i / sum w)`` (``rate``
is the expected number of changed variables; at least one always changes); it moves towards the end
that hurts the learner (the ranking's direction) with probability ``0.5 + bias * w_i``; a continuous
variable moves by ``|N(0, sigma * w_i)|``, a discrete one by at least one grid step, ``|N(0, sigma *
w_i)|`` of its range rounded; a move past an end is reflected back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, VariableRanges
from marl_evo.curriculum.levels import position
from marl_evo.curriculum.ranking import Ranking

__all__ = ["Genomes", "MutationParams", "mutate"]


@dataclass(frozen=True)
class MutationParams:
    rate: float = 1.5
    sigma: float = 0.25
    bias: float = 0.2
    floor: float = 0.1


class Genomes:
    """Maps between genomes (positions) and design-variable values for one ranges file."""

    def __init__(self, ranges: VariableRanges) -> None:
        self.ranges = ranges
        self.grid = np.zeros(len(DESIGN_VARIABLES), np.int64)  # grid steps (0: continuous)
        for i, name in enumerate(DESIGN_VARIABLES):
            r = ranges[name]
            if r.levels is not None:
                self.grid[i] = len(r.levels) - 1
            elif r.integer:
                self.grid[i] = abs(int(r.hardest) - int(r.easiest))

    def snap(self, genome: np.ndarray) -> np.ndarray:
        g = np.clip(np.asarray(genome, dtype=np.float64), 0.0, 1.0)
        d = self.grid > 0
        g[d] = np.round(g[d] * self.grid[d]) / self.grid[d]
        return g

    def values(self, genome: np.ndarray) -> dict[str, float | int]:
        return {n: self.ranges[n].at(float(u)) for n, u in zip(DESIGN_VARIABLES, genome)}

    def genome_of(self, values) -> np.ndarray:
        return self.snap(np.array([position(self.ranges, n, values[n]) for n in DESIGN_VARIABLES]))

    def uniform(self, rng: np.random.Generator) -> np.ndarray:
        """A genome whose values are uniform over the ranges (each grid point equally likely)."""
        g = rng.random(len(DESIGN_VARIABLES))
        d = self.grid > 0
        g[d] = np.floor(g[d] * (self.grid[d] + 1)) / self.grid[d]
        return self.snap(g)


def mutation_weights(ranking: Ranking, floor: float) -> np.ndarray:
    w = ranking.weights()
    return np.array([max(w[n], floor) for n in DESIGN_VARIABLES])


def mutate(rng: np.random.Generator, genome: np.ndarray, ranking: Ranking, genomes: Genomes,
           params: MutationParams = MutationParams()) -> np.ndarray:
    """A mutated copy of ``genome`` (see the module docstring)."""
    w = mutation_weights(ranking, params.floor)
    q = np.minimum(1.0, params.rate * w / w.sum())
    chosen = rng.random(len(w)) < q
    if not chosen.any():
        chosen[int(rng.choice(len(w), p=w / w.sum()))] = True
    out = np.array(genome, dtype=np.float64)
    for i in np.flatnonzero(chosen):
        hurt = ranking.direction(DESIGN_VARIABLES[i])
        sign = hurt if rng.random() < 0.5 + params.bias * w[i] else -hurt
        size = abs(rng.normal(0.0, params.sigma * w[i]))
        steps = genomes.grid[i]
        if steps > 0:
            size = max(1, round(size * steps)) / steps
        u = out[i] + sign * size
        if u < 0.0:
            u = -u
        elif u > 1.0:
            u = 2.0 - u
        out[i] = min(1.0, max(0.0, u))
    return genomes.snap(out)
