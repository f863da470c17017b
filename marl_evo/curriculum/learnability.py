"""Sampling for learnability (SFL; Rutherford et al., "No Regrets", NeurIPS 2024).

Every ``refresh_every`` updates (training iterations; and once at the first update), draw
``candidates`` configs uniformly over the ranges, run ``scoring_episodes`` scoring episodes on each,
estimate its success rate p and keep the ``top_k`` with the largest learnability p (1 - p) (ties to
the earlier draw) as the buffer. Each slot then trains on a config drawn uniformly from the buffer,
or, with probability ``uniform_fraction``, on a fresh uniform draw.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum.base import Curriculum, Proposal, Scorer
from marl_evo.curriculum.levels import hardness, positions
from marl_evo.curriculum.options import check_int, check_number
from marl_evo.curriculum.registry import register_curriculum

__all__ = ["Learnability", "LearnabilityOptions"]


@dataclass(frozen=True)
class LearnabilityOptions:
    """Options of `Learnability` (curricula/learnability.toml explains the defaults)."""

    refresh_every: int = 50
    candidates: int = 64
    scoring_episodes: int = 4
    top_k: int = 16
    uniform_fraction: float = 0.5

    def __post_init__(self) -> None:
        o = "learnability"
        s = object.__setattr__
        s(self, "refresh_every", check_int(o, "refresh_every", self.refresh_every, 1))
        s(self, "candidates", check_int(o, "candidates", self.candidates, 1))
        s(self, "scoring_episodes", check_int(o, "scoring_episodes", self.scoring_episodes, 1))
        s(self, "top_k", check_int(o, "top_k", self.top_k, 1, self.candidates))
        s(self, "uniform_fraction", check_number(o, "uniform_fraction", self.uniform_fraction, 0.0, 1.0, high_open=True))


@register_curriculum("learnability")
class Learnability(Curriculum):
    """SFL (module docstring). A buffer entry's source id is its candidate number (counted over the run)."""

    Options = LearnabilityOptions

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.buffer: list[dict[str, Any]] = []  # {"id", "values", "p", "learnability"}
        self.next_id = 0
        self.since_refresh = 0
        self.refreshes = 0
        self._configs: dict[int, Any] = {}

    def _propose(self, n: int) -> list[Proposal]:
        if not self.buffer:
            raise RuntimeError("learnability: call update(0, scorer) before propose (it fills the buffer)")
        out = []
        for _ in range(n):
            if self.rng.random() < self.options.uniform_fraction:
                out.append(Proposal(self.ranges.sample(self.rng), None))
            else:
                entry = self.buffer[int(self.rng.integers(len(self.buffer)))]
                mid = int(entry["id"])
                if mid not in self._configs:
                    self._configs[mid] = self.config_of(entry["values"])
                out.append(Proposal(self._configs[mid], mid))
        return out

    def _update(self, step: int, scorer: Scorer | None) -> dict[str, Any] | None:
        if self.buffer:
            self.since_refresh += 1
            if self.since_refresh < self.options.refresh_every:
                return None
        self.since_refresh = 0
        return self._refresh(step, scorer)

    def _refresh(self, step: int, scorer: Scorer | None) -> dict[str, Any]:
        o = self.options
        configs = [self.ranges.sample(self.rng) for _ in range(o.candidates)]
        results = self.score(scorer, configs, o.scoring_episodes, "learnability estimates")
        scored = []
        for config, outs in zip(configs, results):
            p = float(np.mean([x.success for x in outs]))
            values = config.variables()
            pos = positions(self.ranges, values)
            scored.append({"id": self.next_id, "values": values, "p": p, "learnability": p * (1.0 - p),
                           "perfscore": float(np.mean([x.perfscore for x in outs])),
                           "hardness": hardness(pos, None), "step": step})
            self.next_id += 1
        order = sorted(range(len(scored)), key=lambda i: (-scored[i]["learnability"], i))
        self.buffer = [scored[i] for i in order[: o.top_k]]
        self._configs = {}
        self.refreshes += 1
        pos = np.array([[positions(self.ranges, e["values"])[n] for n in DESIGN_VARIABLES] for e in self.buffer])
        q = np.quantile(pos, [0.0, 0.25, 0.5, 0.75, 1.0], axis=0)
        return {
            "event": "refresh",
            "refresh": self.refreshes,
            "levels": {n: float(pos[:, i].mean()) for i, n in enumerate(DESIGN_VARIABLES)},
            "spread": {n: [float(v) for v in q[:, i]] for i, n in enumerate(DESIGN_VARIABLES)},
            "buffer": [{"id": e["id"], "values": e["values"], "p": e["p"]} for e in self.buffer],
            "scored": [{"id": e["id"], "fitness": e["learnability"], "hardness": e["hardness"], "p": e["p"],
                        "perfscore": e["perfscore"], "step": step} for e in scored],
        }

    def _get_state(self) -> dict[str, Any]:
        buf = [{"id": e["id"], "values": {k: ("inf" if v == float("inf") else v) for k, v in e["values"].items()},
                "p": e["p"], "learnability": e["learnability"], "perfscore": e["perfscore"],
                "hardness": e["hardness"], "step": e["step"]} for e in self.buffer]
        return {"buffer": buf, "next_id": self.next_id, "since_refresh": self.since_refresh,
                "refreshes": self.refreshes}

    def _set_state(self, state: Mapping[str, Any]) -> None:
        self.buffer = [dict(e, values={k: (float("inf") if v == "inf" else v) for k, v in e["values"].items()})
                       for e in state["buffer"]]
        self.next_id = int(state["next_id"])
        self.since_refresh = int(state["since_refresh"])
        self.refreshes = int(state["refreshes"])
        self._configs = {}
