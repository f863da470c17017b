"""An evolving population of curriculum configs, selected for being learnable and hard.

P members, each a genome (a position per design variable, `marl_evo.curriculum.mutation`). Every
environment slot draws its next config from a random member, except a fraction ``uniform_fraction``
of slots that draw uniformly over the ranges (against forgetting). Every ``generation_every``
updates (training iterations) a generation runs:

1. every ``rerank_every`` generations, the ranking is re-measured through the scorer;
2. members with fewer than ``min_episodes`` training episodes since the last generation get
   ``scoring_episodes`` scoring episodes (counted in `scoring_steps`);
3. fitness = learnability x (1 + ``hardness_weight`` x hardness). Learnability is, with ``fitness =
   "perfscore"``, ``exp(-((m - gate) / width)^2 / 2)`` of the member's mean episode PerfScore m (1 at
   the gate), or with ``"success"`` 4 p (1 - p) of its success rate p (1 at p = 1/2). Hardness is the
   ranking-weighted position over the ``hardness_top`` most hurtful variables (`levels.hardness`).
   The product keeps a config the learner cannot handle unfit however hard it is;
4. every member scored goes to the archive (genome, scores, generation, step);
5. the ``elites`` fittest members stay; the rest are replaced by mutated copies of tournament
   winners (``tournament`` members drawn with replacement, the fittest wins; ties to the earlier).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum.base import Curriculum, EpisodeOutcome, Proposal, Scorer
from marl_evo.curriculum.ect import RANKING_WORDS, load_ranking
from marl_evo.curriculum.levels import hardness
from marl_evo.curriculum.mutation import Genomes, MutationParams, mutate
from marl_evo.curriculum.options import check_choice, check_int, check_number
from marl_evo.curriculum.ranking import Ranking, as_ranking, measure_ranking
from marl_evo.curriculum.registry import register_curriculum
from marl_evo.plain_json import json_restore, json_safe

__all__ = ["FITNESS", "Population", "PopulationOptions", "learnability"]

FITNESS = ("perfscore", "success")
INITS = ("easiest", "uniform")


def learnability(kind: str, perfscores: np.ndarray, successes: np.ndarray, gate: float, width: float) -> float:
    """1 where the learner is at its frontier, towards 0 away from it (see the module docstring)."""
    if len(perfscores) == 0:
        return 0.0
    if kind == "success":
        p = float(np.mean(successes))
        return 4.0 * p * (1.0 - p)
    m = float(np.mean(perfscores))
    return math.exp(-0.5 * ((m - gate) / width) ** 2)


@dataclass(frozen=True)
class PopulationOptions:
    """Options of `Population` (curricula/population.toml explains the defaults)."""

    FILE_FIELDS: ClassVar[tuple[str, ...]] = ("ranking",)
    FILE_WORDS: ClassVar[tuple[str, ...]] = RANKING_WORDS

    size: int = 16
    generation_every: int = 10
    elites: int = 2
    tournament: int = 3
    fitness: str = "perfscore"
    gate: float = 0.75
    width: float = 0.5
    hardness_weight: float = 0.5
    hardness_top: int = 3
    min_episodes: int = 8
    scoring_episodes: int = 8
    uniform_fraction: float = 0.2
    init: str = "easiest"
    mutation_rate: float = 1.5
    mutation_sigma: float = 0.25
    mutation_bias: float = 0.2
    mutation_floor: float = 0.1
    ranking: str = "measure"
    rerank_every: int = 20
    ranking_episodes: int = 16

    def __post_init__(self) -> None:
        o = "population"
        s = object.__setattr__
        s(self, "size", check_int(o, "size", self.size, 2))
        s(self, "generation_every", check_int(o, "generation_every", self.generation_every, 1))
        s(self, "elites", check_int(o, "elites", self.elites, 0, self.size - 1))
        s(self, "tournament", check_int(o, "tournament", self.tournament, 1, self.size))
        check_choice(o, "fitness", self.fitness, FITNESS)
        s(self, "gate", check_number(o, "gate", self.gate, float("-inf"), 1.0))
        s(self, "width", check_number(o, "width", self.width, 0.0, 100.0, low_open=True))
        s(self, "hardness_weight", check_number(o, "hardness_weight", self.hardness_weight, 0.0, 100.0))
        s(self, "hardness_top", check_int(o, "hardness_top", self.hardness_top, 1, len(DESIGN_VARIABLES)))
        s(self, "min_episodes", check_int(o, "min_episodes", self.min_episodes, 0))
        s(self, "scoring_episodes", check_int(o, "scoring_episodes", self.scoring_episodes, 1))
        s(self, "uniform_fraction", check_number(o, "uniform_fraction", self.uniform_fraction, 0.0, 1.0, high_open=True))
        check_choice(o, "init", self.init, INITS)
        s(self, "mutation_rate", check_number(o, "mutation_rate", self.mutation_rate, 0.0, 7.0, low_open=True))
        s(self, "mutation_sigma", check_number(o, "mutation_sigma", self.mutation_sigma, 0.0, 1.0, low_open=True))
        s(self, "mutation_bias", check_number(o, "mutation_bias", self.mutation_bias, 0.0, 0.5))
        s(self, "mutation_floor", check_number(o, "mutation_floor", self.mutation_floor, 0.0, 1.0, low_open=True))
        if not isinstance(self.ranking, str) or not self.ranking:
            raise ValueError(f"{o}.ranking = {self.ranking!r}: expected a sensitivity JSON path or one of {list(RANKING_WORDS)}")
        s(self, "rerank_every", check_int(o, "rerank_every", self.rerank_every, 0))
        s(self, "ranking_episodes", check_int(o, "ranking_episodes", self.ranking_episodes, 2))

    @property
    def mutation(self) -> MutationParams:
        return MutationParams(self.mutation_rate, self.mutation_sigma, self.mutation_bias, self.mutation_floor)


@register_curriculum("population")
class Population(Curriculum):
    """The population curriculum (module docstring)."""

    Options = PopulationOptions

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.genomes = Genomes(self.ranges)
        self.ranking: Ranking | None = load_ranking(self.options.ranking, self.ranges, "population")
        self.ids = np.zeros(0, np.int64)
        self.members = np.zeros((0, len(DESIGN_VARIABLES)))
        self.next_id = 0
        self.generation = 0
        self.since_generation = 0
        self.recent: dict[int, list[tuple[float, bool]]] = {}
        self.archive: list[dict[str, Any]] = []
        self.fitness = np.zeros(0)
        self._configs: dict[int, Any] = {}
        self.started = False

    # ------------------------------------------------------------------ population
    def _new_ids(self, n: int) -> np.ndarray:
        ids = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        self.next_id += n
        return ids

    def _init_population(self) -> None:
        o = self.options
        if o.init == "uniform":
            members = [self.genomes.uniform(self.rng) for _ in range(o.size)]
        else:
            easiest = self.genomes.snap(np.zeros(len(DESIGN_VARIABLES)))
            members = [easiest] + [mutate(self.rng, easiest, self.ranking, self.genomes, o.mutation)
                                   for _ in range(o.size - 1)]
        self.members = np.array(members)
        self.ids = self._new_ids(o.size)
        self.fitness = np.full(o.size, np.nan)
        self.recent = {int(i): [] for i in self.ids}
        self._configs = {}

    def member_config(self, k: int):
        mid = int(self.ids[k])
        if mid not in self._configs:
            self._configs[mid] = self.config_of(self.genomes.values(self.members[k]))
        return self._configs[mid]

    def _measure(self, scorer: Scorer | None) -> Ranking:
        def score(configs, episodes):
            return self.score(scorer, configs, episodes, "measuring the ranking")

        if self.ranker is not None:
            return as_ranking(self.ranker(score))
        return measure_ranking(self.ranges, score, self.options.ranking_episodes)

    # ------------------------------------------------------------------ interface
    def _propose(self, n: int) -> list[Proposal]:
        if not self.started:
            raise RuntimeError("population: call update(0, scorer) before propose (it builds the population)")
        out = []
        for _ in range(n):
            if self.rng.random() < self.options.uniform_fraction:
                out.append(Proposal(self.ranges.sample(self.rng), None))
            else:
                k = int(self.rng.integers(len(self.ids)))
                out.append(Proposal(self.member_config(k), int(self.ids[k])))
        return out

    def _observe(self, outcomes: list[EpisodeOutcome]) -> None:
        for o in outcomes:
            if o.source is not None and int(o.source) in self.recent:
                self.recent[int(o.source)].append((float(o.perfscore), bool(o.success)))

    def _update(self, step: int, scorer: Scorer | None) -> dict[str, Any] | None:
        if not self.started:
            if self.ranking is None:
                self.ranking = self._measure(scorer)
            self._init_population()
            self.started = True
            return self._record(step, "start", [])
        self.since_generation += 1
        if self.since_generation < self.options.generation_every:
            return None
        self.since_generation = 0
        return self._generation(step, scorer)

    def _generation(self, step: int, scorer: Scorer | None) -> dict[str, Any]:
        o = self.options
        events = []
        if o.rerank_every and self.generation > 0 and self.generation % o.rerank_every == 0:
            self.ranking = self._measure(scorer)
            events.append("reranked")
        short = [k for k, mid in enumerate(self.ids) if len(self.recent[int(mid)]) < o.min_episodes]
        scored: dict[int, int] = {}
        if short:
            results = self.score(scorer, [self.member_config(k) for k in short], o.scoring_episodes, "population fitness")
            for k, outs in zip(short, results):
                self.recent[int(self.ids[k])].extend((float(x.perfscore), bool(x.success)) for x in outs)
                scored[k] = len(outs)
        entries = []
        fitness = np.zeros(len(self.ids))
        for k, mid in enumerate(self.ids):
            rec = self.recent[int(mid)]
            ps = np.array([r[0] for r in rec])
            sc = np.array([r[1] for r in rec], dtype=bool)
            learn = learnability(o.fitness, ps, sc, o.gate, o.width)
            hard = hardness(dict(zip(DESIGN_VARIABLES, self.members[k])), self.ranking, o.hardness_top)
            fitness[k] = learn * (1.0 + o.hardness_weight * hard)
            entries.append({
                "generation": self.generation, "step": step, "id": int(mid),
                "genome": [float(u) for u in self.members[k]], "values": self.genomes.values(self.members[k]),
                "fitness": float(fitness[k]), "learnability": float(learn), "hardness": float(hard),
                "perfscore": float(ps.mean()) if len(ps) else None,
                "success": float(sc.mean()) if len(sc) else None,
                "episodes": len(rec), "scoring_episodes": scored.get(k, 0),
            })
        self.archive.extend(entries)
        self.fitness = fitness
        record = self._record(step, "generation", entries, events)
        self._select(fitness)
        self.generation += 1
        return record

    def _select(self, fitness: np.ndarray) -> None:
        o = self.options
        order = sorted(range(len(fitness)), key=lambda k: (-fitness[k], k))
        keep = order[: o.elites]
        new_members = [self.members[k].copy() for k in keep]
        new_ids = [int(self.ids[k]) for k in keep]
        children = o.size - len(keep)
        child_ids = self._new_ids(children)
        for _ in range(children):
            entrants = self.rng.integers(len(fitness), size=o.tournament)
            winner = min(entrants.tolist(), key=lambda k: (-fitness[k], k))
            new_members.append(mutate(self.rng, self.members[winner], self.ranking, self.genomes, o.mutation))
        self.members = np.array(new_members)
        self.ids = np.array(new_ids + child_ids.tolist(), dtype=np.int64)
        self.recent = {int(i): [] for i in self.ids}
        self._configs = {k: v for k, v in self._configs.items() if k in set(new_ids)}

    def _record(self, step: int, event: str, scored: list[dict[str, Any]], events: list[str] | None = None) -> dict[str, Any]:
        g = self.members
        q = np.quantile(g, [0.0, 0.25, 0.5, 0.75, 1.0], axis=0)
        return {
            "event": event,
            "events": events or [event],
            "generation": self.generation,
            "levels": {n: float(g[:, i].mean()) for i, n in enumerate(DESIGN_VARIABLES)},
            "spread": {n: [float(v) for v in q[:, i]] for i, n in enumerate(DESIGN_VARIABLES)},
            "population": [{"id": int(mid), "values": self.genomes.values(g[k])} for k, mid in enumerate(self.ids)],
            "fitness": {"mean": float(np.mean([e["fitness"] for e in scored])) if scored else None,
                        "max": float(np.max([e["fitness"] for e in scored])) if scored else None},
            "scored": scored,
            "gate": self.options.gate,
            "ranking": list(self.ranking.order),
        }

    # ------------------------------------------------------------------ state
    def _get_state(self) -> dict[str, Any]:
        return {
            "started": self.started,
            "ranking": None if self.ranking is None else self.ranking.to_dict(),
            "ids": self.ids.copy(),
            "members": self.members.copy(),
            "fitness": self.fitness.copy(),
            "next_id": self.next_id,
            "generation": self.generation,
            "since_generation": self.since_generation,
            "recent": {str(k): {"perfscore": np.array([r[0] for r in v], np.float64),
                                "success": np.array([r[1] for r in v], bool)} for k, v in self.recent.items()},
            "archive": [dict(e, values=json_safe(e["values"])) for e in self.archive],
        }

    def _set_state(self, state: Mapping[str, Any]) -> None:
        self.started = bool(state["started"])
        self.ranking = None if state["ranking"] is None else Ranking.from_dict(state["ranking"])
        self.ids = np.asarray(state["ids"], np.int64).copy()
        self.members = np.asarray(state["members"], np.float64).copy()
        self.fitness = np.asarray(state["fitness"], np.float64).copy()
        self.next_id = int(state["next_id"])
        self.generation = int(state["generation"])
        self.since_generation = int(state["since_generation"])
        self.recent = {int(k): [(float(p), bool(s)) for p, s in zip(v["perfscore"], v["success"])]
                       for k, v in state["recent"].items()}
        self.archive = [dict(e, values=json_restore(e["values"])) for e in state["archive"]]
        self._configs = {}
