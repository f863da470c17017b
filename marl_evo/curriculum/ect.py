"""The paper's Evolutionary Curriculum Training (ECT), read literally.

Schedule ("Evolutionary Curriculum Training Environment"): start from a sensitivity ranking; train on
the top-ranked variable (the *target*) with every other variable at its easiest step; each time the
rolling training PerfScore reaches the gate (`RollingGate`: a full window whose lower confidence
bound is at least the gate), raise the target one step. Once the target is at its hardest step and
the gate is reached there, one curriculum iteration is done and every other variable is raised one
step. After ``iterations`` (the paper: two) iterations on a variable, the next-ranked variable is the
target, from the step it has reached. When every variable has had its iterations, training stays on
the final config.

Where the paper is vague, this reading: an iteration ends when the learner passes the gate at the
target's hardest step (not the moment it is set there, so it is trained there too); the second
iteration keeps the target at its hardest (``restart = true`` starts it again from its easiest);
only episodes started at the current levels count towards the gate (each change of levels opens a
new stage, and the proposals carry its number as their source). Re-ranking (``rerank_every``
environment steps, off by default) re-measures the ranking through the scorer and reorders the
variables not yet targeted; the level order stays the one chosen at the start.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from marl_evo.config import DESIGN_VARIABLES, EnvConfig
from marl_evo.curriculum.base import Curriculum, EpisodeOutcome, Proposal, Scorer
from marl_evo.curriculum.gate import RollingGate
from marl_evo.curriculum.levels import LEVEL_ORDERS, level_values
from marl_evo.curriculum.options import check_choice, check_int, check_number, check_steps
from marl_evo.curriculum.ranking import Ranking, as_ranking, measure_ranking, paper_ranking, ranking_from_file
from marl_evo.curriculum.registry import register_curriculum

__all__ = ["ECT", "RANKING_WORDS", "ECTOptions", "load_ranking"]

RANKING_WORDS = ("measure", "paper")
"""``ranking`` values that are not files: measure through the scorer at the start, or the paper's table."""


def load_ranking(value: str, ranges, owner: str) -> Ranking | None:
    """The ranking an option names (None for "measure": measured at the first update)."""
    if value == "measure":
        return None
    if value == "paper":
        return paper_ranking()
    try:
        return ranking_from_file(value, ranges)
    except ValueError as exc:
        raise ValueError(f"{owner}.{exc}") from None


@dataclass(frozen=True)
class ECTOptions:
    """Options of `ECT` (see curricula/ect.toml for the reasoning behind the defaults)."""

    FILE_FIELDS: ClassVar[tuple[str, ...]] = ("ranking",)
    FILE_WORDS: ClassVar[tuple[str, ...]] = RANKING_WORDS

    ranking: str = "measure"
    """A sensitivity JSON (relative to the curriculum file), "paper", or "measure" (at the first update)."""
    gate: float = 0.75
    """Rolling training PerfScore (mean episode PerfScore, lower confidence bound) that raises a level."""
    window: int = 200
    """Episodes in the rolling window (full before the gate is tested)."""
    confidence: float = 0.9
    """One-sided confidence of the window's lower bound (0.5: the plain mean)."""
    iterations: int = 2
    """Curriculum iterations per variable before the next-ranked one (the paper: two)."""
    steps: tuple[tuple[str, int], ...] = ()
    """Steps per variable for the variables named here (others: the ranges file's steps)."""
    level_order: str = "paper"
    """"paper": the ranges file's order; "measured": by the ranking sweep's PerfScore."""
    restart: bool = False
    """Start every new iteration with the target at its easiest step again."""
    rerank_every: int = 0
    """Re-measure the ranking every this many environment steps (0: never)."""
    ranking_episodes: int = 50
    """Episodes per point when measuring a ranking (14: each variable's two ends; 29 with the measured order's sweep)."""

    def __post_init__(self) -> None:
        o = "ect"
        if not isinstance(self.ranking, str) or not self.ranking:
            raise ValueError(f"{o}.ranking = {self.ranking!r}: expected a sensitivity JSON path or one of {list(RANKING_WORDS)}")
        object.__setattr__(self, "gate", check_number(o, "gate", self.gate, float("-inf"), 1.0))
        object.__setattr__(self, "window", check_int(o, "window", self.window, 2))
        object.__setattr__(self, "confidence", check_number(o, "confidence", self.confidence, 0.5, 1.0, high_open=True))
        object.__setattr__(self, "iterations", check_int(o, "iterations", self.iterations, 1))
        object.__setattr__(self, "steps", check_steps(o, self.steps))
        check_choice(o, "level_order", self.level_order, LEVEL_ORDERS)
        if not isinstance(self.restart, bool):
            raise ValueError(f"{o}.restart = {self.restart!r}: expected true or false")  # noqa: TRY004
        object.__setattr__(self, "rerank_every", check_int(o, "rerank_every", self.rerank_every, 0))
        object.__setattr__(self, "ranking_episodes", check_int(o, "ranking_episodes", self.ranking_episodes, 2))


@register_curriculum("ect")
class ECT(Curriculum):
    """The paper's schedule over the ranking's variables (module docstring)."""

    Options = ECTOptions

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        o = self.options
        self.gate = RollingGate(o.gate, o.window, o.confidence)
        self.ranking = load_ranking(o.ranking, self.ranges, "ect")
        self.level_ranking = self.ranking
        self.values: dict[str, tuple] | None = None
        if self.ranking is not None or o.level_order == "paper":
            self.values = level_values(self.ranges, dict(o.steps), o.level_order, self.ranking, "ect")
        self.level = {n: 0 for n in DESIGN_VARIABLES}
        self.target: str | None = None
        self.queue: list[str] = []
        self.finished: list[str] = []
        self.iteration = 0
        self.stage = 0
        self.last_rank_step = 0
        if self.ranking is not None:
            self._start_order(self.ranking)
        self._config: EnvConfig | None = None

    # ------------------------------------------------------------------ schedule
    def _start_order(self, ranking: Ranking) -> None:
        order = list(ranking.order)
        self.target, self.queue = order[0], order[1:]

    def _last(self, name: str) -> int:
        return len(self.values[name]) - 1

    def current_values(self) -> dict[str, float | int]:
        return {n: self.values[n][self.level[n]] for n in DESIGN_VARIABLES}

    def config(self) -> EnvConfig:
        if self._config is None:
            self._config = self.config_of(self.current_values())
        return self._config

    def _advance(self) -> str:
        """The gate is reached: raise the target, or end an iteration. Returns the event."""
        t = self.target
        if self.level[t] < self._last(t):
            self.level[t] += 1
            event = "raise"
        else:
            for n in DESIGN_VARIABLES:
                if n != t:
                    self.level[n] = min(self.level[n] + 1, self._last(n))
            self.iteration += 1
            event = "iteration"
            if self.iteration >= self.options.iterations:
                self.finished.append(t)
                self.target = self.queue.pop(0) if self.queue else None
                self.iteration = 0
                event = "next" if self.target is not None else "done"
            elif self.options.restart:
                self.level[t] = 0
        self.stage += 1
        self._config = None
        self.gate.clear()
        return event

    def _measure(self, scorer: Scorer | None) -> Ranking:
        o = self.options
        sweep = 5 if o.level_order == "measured" and self.values is None else 0

        def score(configs, episodes):
            return self.score(scorer, configs, episodes, "measuring the ranking")

        if self.ranker is not None:
            return as_ranking(self.ranker(score))
        return measure_ranking(self.ranges, score, o.ranking_episodes, sweep)

    # ------------------------------------------------------------------ interface
    def _propose(self, n: int) -> list[Proposal]:
        if self.values is None or (self.target is None and not self.finished):
            raise RuntimeError("ect: the ranking is measured at the first update; call update(0, scorer) before propose")
        config = self.config()
        return [Proposal(config, self.stage) for _ in range(n)]

    def _observe(self, outcomes: list[EpisodeOutcome]) -> None:
        self.gate.add(o.perfscore for o in outcomes if o.training and o.source == self.stage)

    def _update(self, step: int, scorer: Scorer | None) -> dict[str, Any] | None:
        events = []
        if self.ranking is None:
            self.ranking = self._measure(scorer)
            self.level_ranking = self.ranking
            if self.values is None:
                self.values = level_values(self.ranges, dict(self.options.steps), self.options.level_order,
                                           self.ranking, "ect")
            self._start_order(self.ranking)
            self.last_rank_step = step
            events.append("ranked")
        elif self.options.rerank_every and step - self.last_rank_step >= self.options.rerank_every:
            self.ranking = self._measure(scorer)
            self.queue = [n for n in self.ranking.order if n in self.queue]
            self.last_rank_step = step
            events.append("reranked")
        window = self.gate.summary()
        if self.target is not None and self.gate.reached():
            events.append(self._advance())
        return {
            "event": events[-1] if events else None,
            "events": events,
            "target": self.target,
            "iteration": self.iteration,
            "stage": self.stage,
            "gate": self.options.gate,
            "window": window,
            "levels": {n: self.level[n] / max(1, self._last(n)) for n in DESIGN_VARIABLES},
            "level_index": dict(self.level),
            "values": self.current_values(),
            "ranking": list(self.ranking.order),
            "queue": list(self.queue),
            "finished": list(self.finished),
        }

    # ------------------------------------------------------------------ state
    def _get_state(self) -> dict[str, Any]:
        return {
            "ranking": None if self.ranking is None else self.ranking.to_dict(),
            "level_ranking": None if self.level_ranking is None else self.level_ranking.to_dict(),
            "level": dict(self.level),
            "target": self.target,
            "queue": list(self.queue),
            "finished": list(self.finished),
            "iteration": self.iteration,
            "stage": self.stage,
            "last_rank_step": self.last_rank_step,
            "gate": self.gate.state(),
        }

    def _set_state(self, state: Mapping[str, Any]) -> None:
        self.ranking = None if state["ranking"] is None else Ranking.from_dict(state["ranking"])
        self.level_ranking = None if state["level_ranking"] is None else Ranking.from_dict(state["level_ranking"])
        o = self.options
        self.values = None
        if self.level_ranking is not None or o.level_order == "paper":
            self.values = level_values(self.ranges, dict(o.steps), o.level_order, self.level_ranking, "ect")
        self.level = {n: int(v) for n, v in state["level"].items()}
        self.target = state["target"]
        self.queue = list(state["queue"])
        self.finished = list(state["finished"])
        self.iteration = int(state["iteration"])
        self.stage = int(state["stage"])
        self.last_rank_step = int(state["last_rank_step"])
        self.gate.load(state["gate"])
        self._config = None
