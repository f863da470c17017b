"""A synthetic learner for curriculum tests: its success is a known function of the config and of time.

success probability p = sigmoid(slope * (skill - difficulty)), with difficulty the weighted mean of
the config's positions (0 easiest, 1 hardest end of the ranges file) and skill = skill0 + rate *
(training steps so far). A success scores PerfScore 1 in 40 steps, a failure -0.6 in 20 steps, so
mean PerfScore = 1.6 p - 0.6 and the 0.75 gate is reached at p = 0.84375.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, VariableRanges, paper_ranges
from marl_evo.curriculum import EpisodeOutcome
from marl_evo.curriculum.levels import positions

WIN, LOSS = 1.0, -0.6
WIN_STEPS, LOSS_STEPS = 40, 20


def gate_p(gate: float) -> float:
    return (gate - LOSS) / (WIN - LOSS)


class SyntheticLearner:
    def __init__(self, weights: Mapping[str, float], *, skill0: float = 0.2, rate: float = 2e-6,
                 slope: float = 12.0, seed: int = 0, ranges: VariableRanges | None = None) -> None:
        self.ranges = ranges or paper_ranges()
        self.weights = {n: float(weights.get(n, 0.0)) for n in DESIGN_VARIABLES}
        self.total = sum(abs(w) for w in self.weights.values())
        self.skill0, self.rate, self.slope = skill0, rate, slope
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.calls: list[tuple[list[EnvConfig], int, int, list[list[EpisodeOutcome]]]] = []

    @property
    def skill(self) -> float:
        return self.skill0 + self.rate * self.steps

    def difficulty(self, config: EnvConfig) -> float:
        pos = positions(self.ranges, config.variables())
        d = 0.0
        for n, w in self.weights.items():
            d += w * (pos[n] if w >= 0 else 1.0 - pos[n])
        return d / self.total

    def p(self, config: EnvConfig) -> float:
        return 1.0 / (1.0 + math.exp(-self.slope * (self.skill - self.difficulty(config))))

    def frontier(self, gate: float = 0.75) -> float:
        """The difficulty at which mean PerfScore equals the gate, now."""
        q = gate_p(gate)
        return self.skill - math.log(q / (1 - q)) / self.slope

    def _outcome(self, config: EnvConfig, source, rng, training: bool) -> EpisodeOutcome:
        win = bool(rng.random() < self.p(config))
        return EpisodeOutcome(
            config=config, source=source, perfscore=WIN if win else LOSS, goal_term=1.0 if win else 0.0,
            wall_term=0.0, pedestrian_term=0.0 if win else LOSS, success=win, collisions=0 if win else 1,
            length=WIN_STEPS if win else LOSS_STEPS, training=training,
        )

    def train(self, proposals) -> list[EpisodeOutcome]:
        """One training episode per proposal; the learner improves with the steps."""
        out = [self._outcome(p.config, p.source, self.rng, True) for p in proposals]
        self.steps += sum(o.length for o in out)
        return out

    def scorer(self, configs, episodes_per_config: int, seed: int) -> list[list[EpisodeOutcome]]:
        """Scoring episodes (seeded by ``seed``; they do not train the learner)."""
        rng = np.random.default_rng(seed)
        out = [[self._outcome(c, None, rng, False) for _ in range(episodes_per_config)] for c in configs]
        self.calls.append((list(configs), episodes_per_config, seed, out))
        return out

    def snapshot(self) -> SyntheticLearner:
        return copy.deepcopy(self)


def run(curriculum, learner: SyntheticLearner, iterations: int, envs: int = 32, first: bool = True) -> list:
    """A minimal training loop: update(0) first, then per iteration one episode per slot."""
    records = []
    if first:
        records.append(curriculum.update(0, learner.scorer))
    for _ in range(iterations):
        outcomes = learner.train(curriculum.propose(envs))
        curriculum.observe(outcomes)
        records.append(curriculum.update(learner.steps + curriculum.scoring_steps, learner.scorer))
    return records


def same(a, b) -> bool:
    """Deep equality of plain data with numpy arrays (bit for bit)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b and type(a) is type(b)
