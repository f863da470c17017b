"""The study's config (``curricula/study.toml``): which methods, seeds and budget, which evaluation sets.

Every method trains the same learner (the base training config: model, PPO settings, environment) from
scratch, once per seed, under its own curriculum, for the same ``total_steps`` environment steps
(training plus the curriculum's scoring episodes). Paths are relative to the study file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from marl_evo.config import DESIGN_VARIABLES, load_toml
from marl_evo.fields import check_keys
from marl_evo.training.config import check_int

__all__ = ["GOALS", "MODES", "Method", "SetSpec", "StudyConfig", "load_study"]

GOALS = ("goal", "waypoint")
"""What the learning robot sees as its goal: the episode's goal, or the hierarchical navigator's waypoint."""

MODES = ("plain", "wp+")
"""How a trained policy is evaluated: on its own, or inside the hierarchical navigator (``wp+``)."""


@dataclass(frozen=True)
class Method:
    """One curriculum under study: ``name`` (its label), ``curriculum`` (a curriculum TOML), what the
    policy sees as its goal (``goal``: one of `GOALS`) and how its runs are evaluated (``evaluate``: modes
    of `MODES`; the first validates and chooses the checkpoint, every one is tested; by default "wp+"
    for a waypoint-trained policy and "plain" otherwise)."""

    name: str
    curriculum: Path
    goal: str = "goal"
    evaluate: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name:
            raise ValueError(f"methods: name = {self.name!r}; expected a non-empty name without '/'")
        if self.goal not in GOALS:
            raise ValueError(f"methods.{self.name}: goal = {self.goal!r}; expected one of {list(GOALS)}")
        bad = [m for m in self.evaluate if m not in MODES]
        if bad or len(set(self.evaluate)) != len(self.evaluate):
            raise ValueError(f"methods.{self.name}: evaluate = {list(self.evaluate)!r}; expected distinct modes "
                             f"of {list(MODES)}")

    @property
    def modes(self) -> tuple[str, ...]:
        """The evaluation modes, the first choosing the checkpoint."""
        return self.evaluate or (("wp+",) if self.goal == "waypoint" else ("plain",))

    def row(self, mode: str) -> str:
        """The report's label of this method evaluated in ``mode``."""
        return self.name if mode == self.modes[0] else f"{self.name} ({mode})"

    def test_key(self, checkpoint: str, mode: str) -> str:
        """The evaluation key of a chosen checkpoint in ``mode`` (the first mode's is the checkpoint's own)."""
        return checkpoint if mode == self.modes[0] else f"{checkpoint}#{mode}"


@dataclass(frozen=True)
class SetSpec:
    """An evaluation set: ``configs`` configs drawn with ``seed``, ``episodes`` episodes on each (episode
    seeds ``seed + k``, below the training seeds, so no evaluation episode was ever trained on).
    ``ranges`` overrides variables' ranges ([low, high]; integers stay integers), e.g. out of range."""

    configs: int
    episodes: int
    seed: int
    ranges: tuple[tuple[str, tuple[float, float]], ...] = ()

    @classmethod
    def from_dict(cls, source: str, data: Mapping[str, Any], *, configs_needed: bool = True) -> SetSpec:
        check_keys(source, data, ("configs", "episodes", "seed") + (("ranges",) if configs_needed else ()))
        configs = check_int(source, "configs", data.get("configs", 1), 1) if configs_needed else 0
        ranges = []
        for name, bounds in dict(data.get("ranges", {})).items():
            if name not in DESIGN_VARIABLES:
                raise ValueError(f"{source}.ranges: unknown variable {name!r}; expected one of {list(DESIGN_VARIABLES)}")
            if not isinstance(bounds, (list, tuple)) or len(bounds) != 2 or not all(
                    isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds) or bounds[0] > bounds[1]:
                raise ValueError(f"{source}.ranges.{name} = {bounds!r}; expected [low, high] numbers with low <= high")
            ranges.append((name, (bounds[0], bounds[1])))
        return cls(configs, check_int(source, "episodes", data.get("episodes"), 1), check_int(source, "seed", data.get("seed"), 0),
                   tuple(ranges))


@dataclass(frozen=True)
class StudyConfig:
    """The whole study; see the module docstring and ``curricula/study.toml``."""

    name: str
    training: Path
    ranges: Path
    methods: tuple[Method, ...]
    seeds: tuple[int, ...]
    total_steps: int
    validate_every: int
    validation: SetSpec
    test_uniform: SetSpec
    test_hardest: SetSpec
    test_out_of_range: SetSpec
    baselines: tuple[str, ...] = ()
    eval_num_envs: int = 16
    overrides: Mapping[str, Any] = field(default_factory=dict)
    source: str = "study"

    def method(self, name: str) -> Method:
        for m in self.methods:
            if m.name == name:
                return m
        raise ValueError(f"unknown method {name!r}; the study has {[m.name for m in self.methods]}")

    def quick(self) -> StudyConfig:
        """The same study at a size that runs in a test: two methods, two seeds, a few iterations, small
        sets, small training batches."""
        small = {"num_envs": 4, "runner": {"num_steps_per_env": 8, "save_interval": 2},
                 "algorithm": {"num_learning_epochs": 1, "num_mini_batches": 1}}
        return replace(
            self, methods=self.methods[:2], seeds=self.seeds[:2], total_steps=4 * 4 * 8, validate_every=2 * 4 * 8,
            validation=replace(self.validation, configs=2, episodes=2),
            test_uniform=replace(self.test_uniform, configs=3, episodes=2),
            test_hardest=replace(self.test_hardest, episodes=2),
            test_out_of_range=replace(self.test_out_of_range, configs=1, episodes=2),
            baselines=tuple(b for b in self.baselines if b == "straight"), eval_num_envs=2,
            overrides=merge_tables(self.overrides, small),
        )


def merge_tables(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``changes`` applied, nested tables merged key by key."""
    out = dict(base)
    for k, v in changes.items():
        out[k] = merge_tables(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


KEYS = ("name", "training", "ranges", "methods", "seeds", "total_steps", "validate_every", "validation", "test", "baselines",
        "eval_num_envs", "overrides")
TEST_SETS = ("uniform", "hardest", "out_of_range")


def load_study(path: str | Path) -> StudyConfig:
    """A study TOML as a `StudyConfig`; unknown keys and out-of-range values raise a ValueError naming them."""
    path = Path(path).expanduser().resolve()
    source = str(path)
    if not path.is_file():
        raise ValueError(f"study config {source!r}: file not found")
    data = load_toml(path)
    check_keys(source, data, KEYS)
    here = path.parent
    training = here / str(data.get("training", ""))
    if not training.is_file():
        raise ValueError(f"{source}: training = {data.get('training')!r}: no such training config")
    ranges = here / str(data.get("ranges", ""))
    if not ranges.is_file():
        raise ValueError(f"{source}: ranges = {data.get('ranges')!r}: no such ranges file (the training ranges)")
    methods = []
    for i, m in enumerate(data.get("methods", [])):
        check_keys(f"{source}: methods[{i}]", m, ("name", "curriculum", "goal", "evaluate"))
        curriculum = here / str(m.get("curriculum", ""))
        if not curriculum.is_file():
            raise ValueError(f"{source}: methods[{i}].curriculum = {m.get('curriculum')!r}: no such curriculum file")
        modes = m.get("evaluate", [])
        if not isinstance(modes, list) or not all(isinstance(x, str) for x in modes):
            raise ValueError(f"{source}: methods[{i}].evaluate = {modes!r}; expected a list of modes of {list(MODES)}")
        methods.append(Method(str(m.get("name", "")), curriculum, str(m.get("goal", "goal")), tuple(modes)))
    if not methods:
        raise ValueError(f"{source}: methods: expected at least one [[methods]] table")
    if len({m.name for m in methods}) != len(methods):
        raise ValueError(f"{source}: methods: names must be distinct")
    seeds = data.get("seeds", [])
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"{source}: seeds = {seeds!r}; expected a list of distinct non-negative integers")
    seeds = tuple(check_int(source, "seeds[]", s, 0) for s in seeds)
    tests = dict(data.get("test", {}))
    check_keys(f"{source}: test", tests, TEST_SETS)
    missing = [t for t in TEST_SETS if t not in tests]
    if missing:
        raise ValueError(f"{source}: test: missing table(s) {missing}; expected {list(TEST_SETS)}")
    if "validation" not in data:
        raise ValueError(f"{source}: missing the [validation] table")
    baselines = data.get("baselines", [])
    if not isinstance(baselines, list) or not all(isinstance(b, str) for b in baselines):
        raise ValueError(f"{source}: baselines = {baselines!r}; expected a list of policy specs")
    total = check_int(source, "total_steps", data.get("total_steps"), 1)
    every = check_int(source, "validate_every", data.get("validate_every"), 1)
    if every > total:
        raise ValueError(f"{source}: validate_every = {every} is larger than total_steps = {total}")
    overrides = data.get("overrides", {})
    if not isinstance(overrides, Mapping):
        raise ValueError(f"{source}: overrides: expected a table of training-config keys")
    return StudyConfig(
        name=str(data.get("name", path.stem)), training=training, ranges=ranges, methods=tuple(methods), seeds=seeds,
        total_steps=total, validate_every=every,
        validation=SetSpec.from_dict(f"{source}: validation", data["validation"]),
        test_uniform=SetSpec.from_dict(f"{source}: test.uniform", tests["uniform"]),
        test_hardest=SetSpec.from_dict(f"{source}: test.hardest", tests["hardest"], configs_needed=False),
        test_out_of_range=SetSpec.from_dict(f"{source}: test.out_of_range", tests["out_of_range"]),
        baselines=tuple(baselines), eval_num_envs=check_int(source, "eval_num_envs", data.get("eval_num_envs", 16), 1),
        overrides=dict(overrides), source=source,
    )
