"""The curriculum interface: proposals, episode outcomes, scorers, the base class and plain-data state.

A `Curriculum` owns one numpy Generator (seeded from the run seed) and keeps all of its state in
plain data, so that `state_dict` / `load_state_dict` resume a run bit for bit. See the package
docstring for how a training loop drives it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Protocol

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, VariableRanges

__all__ = [
    "Curriculum",
    "EpisodeOutcome",
    "Proposal",
    "Scorer",
    "check_plain",
    "generator_from_state",
    "generator_state",
]


@dataclass(frozen=True)
class Proposal:
    """The config one environment slot runs next and who proposed it (a member or stage id, or None)."""

    config: EnvConfig
    source: int | None = None


@dataclass(frozen=True)
class EpisodeOutcome:
    """What one finished episode gave, as a curriculum sees it.

    ``perfscore`` is the episode PerfScore (the sum of the three terms); ``success`` is the goal reached
    without any collision; ``length`` is the episode's environment steps; ``training`` is False for an
    episode run only to score a config (it is counted in `Curriculum.scoring_steps`).
    """

    config: EnvConfig
    source: int | None
    perfscore: float
    goal_term: float
    wall_term: float
    pedestrian_term: float
    success: bool
    collisions: int
    length: int
    training: bool = True

    @property
    def variables(self) -> dict[str, float | int]:
        return self.config.variables()

    @classmethod
    def from_record(cls, record: Any, config: EnvConfig, source: int | None = None,
                    training: bool = False) -> EpisodeOutcome:
        """The outcome of an evaluation `EpisodeRecord` (`marl_evo.evaluation.rollout`)."""
        return cls(
            config=config, source=source, perfscore=float(record.perfscore), goal_term=float(record.goal_term),
            wall_term=float(record.wall_term), pedestrian_term=float(record.pedestrian_term),
            success=bool(record.success), collisions=int(record.collisions), length=int(record.steps),
            training=training,
        )


class Scorer(Protocol):
    """Runs the current policy: ``episodes_per_config`` episodes on each config, seeds ``seed ..``;
    outcomes per config, in order (``training`` False)."""

    def __call__(self, configs: list[EnvConfig], episodes_per_config: int, seed: int) -> list[list[EpisodeOutcome]]:
        ...


# ---------------------------------------------------------------------------------------- plain data
def generator_state(gen: np.random.Generator) -> dict[str, Any]:
    """A Generator's bit-generator state as plain data: every integer (128-bit ones too) as a string."""

    def conv(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {str(k): conv(v) for k, v in x.items()}
        if isinstance(x, bool):
            return x
        if isinstance(x, (int, np.integer)):
            return str(int(x))
        return x

    return conv(gen.bit_generator.state)


def generator_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    """The Generator `generator_state` describes (its bit generator by name)."""

    def back(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {k: back(v) for k, v in x.items()}
        if isinstance(x, str) and x.lstrip("-").isdigit():
            return int(x)
        return x

    plain = back(dict(state))
    bit = getattr(np.random, str(plain["bit_generator"]))()
    bit.state = plain
    return np.random.Generator(bit)


_PLAIN = (str, int, float, bool, type(None), np.ndarray)


def check_plain(x: Any, where: str = "state") -> None:
    """Raise TypeError unless ``x`` is dicts (string keys), lists, str, int, float, bool, None or arrays."""
    if isinstance(x, Mapping):
        for k, v in x.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: key {k!r} is not a string")
            check_plain(v, f"{where}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            check_plain(v, f"{where}[{i}]")
    elif not isinstance(x, _PLAIN) or isinstance(x, np.generic):
        raise TypeError(f"{where}: {type(x).__name__} is not plain data")


# ------------------------------------------------------------------------------------------ the base
class Curriculum:
    """Base class: decides the configs of upcoming episodes and adapts to the outcomes.

    Subclasses set ``name`` and ``Options`` (a frozen dataclass) and implement `_propose`, and
    optionally `_observe`, `_update`, `_get_state` and `_set_state`. The base keeps the generator,
    the scoring-step count and the training statistics between updates.
    """

    name: ClassVar[str] = ""
    Options: ClassVar[type] = object
    outcome_free: ClassVar[bool] = False
    """True where the proposals do not depend on what the curriculum observes or how it is updated:
    ``propose(a)`` then ``propose(b)`` gives what ``propose(a + b)`` gives, whatever happens between, so
    a learner may draw them ahead (and draw their scenarios in a worker)."""

    def __init__(self, options: Any, ranges: VariableRanges, seed: int | np.random.SeedSequence = 0,
                 *, ranker: Callable[..., Any] | None = None) -> None:
        if not isinstance(options, self.Options):
            raise TypeError(f"{self.name}: options must be {self.Options.__name__}, got {type(options).__name__}")
        self.options = options
        self.ranges = ranges
        self.ranker = ranker
        self.rng = np.random.default_rng(seed)
        self._scoring_steps = 0
        self._scoring_episodes = 0
        self.updates = 0
        self.records = 0
        self._since = {"episodes": 0, "perfscore": 0.0, "success": 0, "steps": 0}

    # ------------------------------------------------------------------ the interface
    def propose(self, n: int) -> list[Proposal]:
        """The configs of the next ``n`` episodes (one per environment slot that starts one), in order."""
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"propose: n = {n!r}: expected a non-negative integer")
        out = self._propose(n) if n else []
        if len(out) != n:
            raise RuntimeError(f"{self.name}: proposed {len(out)} configs for {n} slots")
        return out

    def observe(self, outcomes: Sequence[EpisodeOutcome]) -> None:
        """Every finished training episode (scoring episodes are seen inside `update`)."""
        outcomes = list(outcomes)
        for o in outcomes:
            self._since["episodes"] += 1
            self._since["perfscore"] += float(o.perfscore)
            self._since["success"] += int(bool(o.success))
            self._since["steps"] += int(o.length)
        self._observe(outcomes)

    def update(self, step: int, scorer: Scorer | None = None) -> dict[str, Any] | None:
        """Between training iterations (``step``: the run's environment steps so far, scoring included;
        call it once with step 0 before the first `propose`). May run scoring episodes through
        ``scorer``. Returns the record for ``curriculum.jsonl``, or None."""
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0:
            raise ValueError(f"update: step = {step!r}: expected a non-negative integer")
        body = self._update(int(step), scorer)
        self.updates += 1
        if body is None:
            return None
        since = self._since
        n = since["episodes"]
        record = {
            "step": int(step),
            "update": self.updates - 1,
            "curriculum": self.name,
            "scoring_steps": self._scoring_steps,
            "scoring_episodes": self._scoring_episodes,
            "train": {
                "episodes": n,
                "steps": since["steps"],
                "perfscore": since["perfscore"] / n if n else None,
                "success": since["success"] / n if n else None,
            },
        }
        record.update(body)
        self._since = {"episodes": 0, "perfscore": 0.0, "success": 0, "steps": 0}
        self.records += 1
        return record

    @property
    def scoring_steps(self) -> int:
        """Environment steps spent on scoring episodes so far (counted apart from training)."""
        return self._scoring_steps

    @property
    def scoring_episodes(self) -> int:
        return self._scoring_episodes

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly, as plain data."""
        state = {
            "name": self.name,
            "options": self._settings(),
            "rng": generator_state(self.rng),
            "scoring_steps": self._scoring_steps,
            "scoring_episodes": self._scoring_episodes,
            "updates": self.updates,
            "records": self.records,
            "since": dict(self._since),
            "own": self._get_state(),
        }
        check_plain(state)
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict` (of a curriculum built from the same config)."""
        if state.get("name") != self.name:
            raise ValueError(f"curriculum state is for {state.get('name')!r}, not {self.name!r}")
        if state.get("options") != self._settings():
            raise ValueError(f"{self.name}: the saved curriculum state was made with other options: {state.get('options')}")
        self.rng = generator_from_state(state["rng"])
        self._scoring_steps = int(state["scoring_steps"])
        self._scoring_episodes = int(state["scoring_episodes"])
        self.updates = int(state["updates"])
        self.records = int(state["records"])
        self._since = {k: (float(v) if k == "perfscore" else int(v)) for k, v in state["since"].items()}
        self._set_state(state["own"])

    def _settings(self) -> dict[str, Any]:
        """The options a saved state must match: every option except file paths (a moved checkout
        still resumes; what was read from a file, such as the ranking, is in the state itself)."""
        files = set(getattr(self.Options, "FILE_FIELDS", ()))
        return {k: v for k, v in options_dict(self.options).items() if k not in files}

    # ------------------------------------------------------------------ for subclasses
    def _propose(self, n: int) -> list[Proposal]:
        raise NotImplementedError

    def _observe(self, outcomes: list[EpisodeOutcome]) -> None:
        pass

    def _update(self, step: int, scorer: Scorer | None) -> dict[str, Any] | None:
        return {}

    def _get_state(self) -> dict[str, Any]:
        return {}

    def _set_state(self, state: Mapping[str, Any]) -> None:
        pass

    def config_of(self, values: Mapping[str, Any]) -> EnvConfig:
        """The ranges' fixed parameters with these design variables."""
        return self.ranges.base.replace(**{k: values[k] for k in DESIGN_VARIABLES if k in values})

    def score(self, scorer: Scorer | None, configs: Sequence[EnvConfig], episodes: int,
              why: str = "scoring") -> list[list[EpisodeOutcome]]:
        """Scoring episodes through ``scorer`` (seeds drawn from this curriculum's generator); their
        steps are added to `scoring_steps`."""
        if scorer is None:
            raise ValueError(f"{self.name}: {why} needs a scorer (the training loop passes one to update)")
        configs = list(configs)
        if not configs:
            return []
        seed = int(self.rng.integers(0, 2**31 - 1 - episodes))
        results = scorer(configs, int(episodes), seed)
        if len(results) != len(configs) or any(len(r) != episodes for r in results):
            raise RuntimeError(f"{self.name}: the scorer returned {[len(r) for r in results]} outcomes for "
                               f"{len(configs)} configs x {episodes} episodes")
        for per_config in results:
            for o in per_config:
                self._scoring_steps += int(o.length)
                self._scoring_episodes += 1
        return results


def options_dict(options: Any) -> dict[str, Any]:
    """A frozen options dataclass as plain data (tuples as lists, nested tables as dicts)."""

    def conv(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {str(k): conv(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [conv(v) for v in x]
        if isinstance(x, float) and math.isnan(x):
            return None
        return x

    return {f.name: conv(getattr(options, f.name)) for f in fields(options)}
