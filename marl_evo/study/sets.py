"""The study's evaluation sets: lists of configs with their episode seeds, drawn once from their seeds.

* validation: configs drawn uniformly over the training ranges; it chooses each run's checkpoint and
  the shipped policy, and draws the learning curves;
* test "uniform" (a): more configs drawn the same way, from another seed;
* test "hardest" (b): one config per design variable, that variable at its hardest end and every other
  one moderate;
* test "out_of_range" (c): configs drawn over the training ranges with some ranges replaced by values
  beyond them (more rooms, more and faster pedestrians).

Every drawn set (validation, (a), (c)) takes a ``ranges`` table of its own (e.g. a validation set of one-room
maps only: ``ranges = { room_number = [1, 1] }``); the hardest set is not drawn and takes none.

Episode seeds are ``seed + k`` (the same for every config of a set: configs are compared on the same
draws), far below the training environment's seeds (`marl_evo.vec_env.TRAINING_SEED_BASE`), so no
evaluation episode is a training episode. Nothing here is used to choose anything but the validation set.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, VariableRange, VariableRanges
from marl_evo.study.config import SetSpec, StudyConfig

__all__ = ["EvalSet", "evaluation_sets", "set_ranges", "test_sets", "validation_set"]


@dataclass(frozen=True)
class EvalSet:
    """Named configs, each evaluated on ``seeds``."""

    name: str
    configs: tuple[tuple[str, EnvConfig], ...]
    seeds: tuple[int, ...]

    @property
    def episodes(self) -> int:
        return len(self.configs) * len(self.seeds)


def _seeds(spec: SetSpec) -> tuple[int, ...]:
    return tuple(range(spec.seed, spec.seed + spec.episodes))


def set_ranges(ranges: VariableRanges, spec: SetSpec) -> VariableRanges:
    """``ranges`` with the set's own overridden ranges (integers stay integers), e.g. (c)'s out of range."""
    table = {r.name: r for r in ranges.ranges}
    for name, (low, high) in spec.ranges:
        table[name] = VariableRange(name, low, high)
    return replace(ranges, ranges=tuple(table[n] for n in DESIGN_VARIABLES))


def _drawn(name: str, ranges: VariableRanges, spec: SetSpec) -> EvalSet:
    """``spec.configs`` configs drawn from its seed over ``ranges`` with the set's own ``ranges`` overrides."""
    ranges = set_ranges(ranges, spec)
    rng = np.random.default_rng([spec.seed, 0x5E7])
    width = len(str(spec.configs - 1))
    configs = tuple((f"{name}-{i:0{width}d}", ranges.sample(rng)) for i in range(spec.configs))
    return EvalSet(name, configs, _seeds(spec))


def validation_set(study: StudyConfig, ranges: VariableRanges) -> EvalSet:
    return _drawn("validation", ranges, study.validation)


def test_sets(study: StudyConfig, ranges: VariableRanges) -> list[EvalSet]:
    """The three held-out sets, (a), (b), (c)."""
    moderate = ranges.moderate()
    hardest = tuple((f"hardest {r.name}", moderate.replace(**{r.name: r.hardest})) for r in ranges.ranges)
    return [
        _drawn("uniform", ranges, study.test_uniform),
        EvalSet("hardest", hardest, _seeds(study.test_hardest)),
        _drawn("out_of_range", ranges, study.test_out_of_range),
    ]


def evaluation_sets(study: StudyConfig) -> tuple[EvalSet, list[EvalSet]]:
    """(validation set, test sets) of a study, from its ranges file."""
    ranges = VariableRanges.from_toml(study.ranges)
    return validation_set(study, ranges), test_sets(study, ranges)
