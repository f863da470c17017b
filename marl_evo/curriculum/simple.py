"""The two baselines without adaptation: uniform draws over the training ranges, and the hardest config."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum.base import Curriculum, Proposal, Scorer
from marl_evo.curriculum.levels import positions
from marl_evo.curriculum.registry import register_curriculum

__all__ = ["FixedHardest", "Uniform"]


@dataclass(frozen=True)
class NoOptions:
    """This curriculum has no options."""


@register_curriculum("uniform")
class Uniform(Curriculum):
    """Every episode's config drawn uniformly over the training ranges (`VariableRanges.sample`): each
    continuous variable uniform between its ends, each integer and each level equally likely."""

    Options = NoOptions
    outcome_free = True

    def _propose(self, n: int) -> list[Proposal]:
        return [Proposal(self.ranges.sample(self.rng)) for _ in range(n)]

    def _update(self, step: int, scorer: Scorer | None) -> dict[str, Any] | None:
        return {"event": None}


@register_curriculum("fixed_hardest")
class FixedHardest(Curriculum):
    """Every episode at the hardest end of every variable."""

    Options = NoOptions
    outcome_free = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.config = self.ranges.hardest()

    def _propose(self, n: int) -> list[Proposal]:
        return [Proposal(self.config) for _ in range(n)]

    def _update(self, step: int, scorer: Scorer | None) -> dict[str, Any] | None:
        values = {n: self.config.variables()[n] for n in DESIGN_VARIABLES}
        return {"event": None, "levels": positions(self.ranges, values), "values": values}
