"""Which episode each slot of a training batch runs next, when a curriculum decides.

`CrowdVecEnv` (the rsl-rl face) knows nothing of curricula: it asks the ``slots`` object it was given
for the next episodes of the slots whose episodes ended, and hands it the finished robot episodes. This
module is that object for a curriculum (`marl_evo.curriculum.Curriculum`): each slot whose episode ended
gets ``curriculum.propose(k)`` (slots in order, after the finished episodes went to
``curriculum.observe`` as `EpisodeOutcome`s), and the slots' configs and proposal sources are part of the
environment's state, so a run resumes exactly.

A curriculum whose proposals do not depend on what it observes (``outcome_free``: uniform, fixed) can
say its next episodes' configs before they start (`upcoming`): the environment then has their scenarios
drawn ahead in a worker process, as it does for a single config. Proposals drawn ahead wait in a queue
that is part of the state, and every start takes from that queue first, so the episodes are the same
with and without drawing ahead.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.curriculum.base import EpisodeOutcome, Proposal
from marl_evo.world.placement import PlacementError
from marl_evo.world.scenario import Scenario, build_scenario

__all__ = ["PLACEMENT_TRIES", "CurriculumSlots"]

PLACEMENT_TRIES = 20
"""Seeds tried for a curriculum's config whose agents cannot be placed apart before the error is raised."""


class CurriculumSlots:
    """The curriculum's episodes for the slots of one `CrowdVecEnv` (pass it as ``slots``).

    Args:
        curriculum: proposes each episode's config and observes every finished robot episode.
    """

    state_keys = frozenset(("configs", "sources"))
    """The environment-state keys this object adds: each slot's config (``EnvConfig.to_dict``) and the
    source (a curriculum's proposal id) that proposed it."""
    optional_state_keys = frozenset(("queued",))
    """Keys a state may hold or not: the proposals drawn ahead and not started yet (a state saved before
    they existed has none)."""

    def __init__(self, curriculum: Any) -> None:
        self.curriculum = curriculum
        self.sources: list[int | None] = []
        self.queued: list[Proposal] = []
        """Proposals drawn ahead (`upcoming`) that no slot has started yet, in order."""
        self.placement_redraws = 0
        """Episodes drawn again because their agents could not be placed apart."""

    @property
    def draws_ahead(self) -> bool:
        """Whether the curriculum's next proposals can be known before the episodes start (its proposals
        do not depend on what it observes)."""
        return bool(getattr(self.curriculum, "outcome_free", False))

    def upcoming(self, n: int) -> list[EnvConfig]:
        """The configs of the next ``n`` episodes to start, drawing proposals ahead into the queue; none
        before the curriculum is ready or for a curriculum that cannot draw ahead."""
        if not (self.draws_ahead and self.ready):
            return []
        if len(self.queued) < n:
            self.queued.extend(self.curriculum.propose(n - len(self.queued)))
        return [p.config for p in self.queued[:n]]

    def _next(self, n: int) -> list[Proposal]:
        """The next ``n`` proposals: the queue's first, then fresh ones from the curriculum."""
        taken, self.queued = self.queued[:n], self.queued[n:]
        return taken + (self.curriculum.propose(n - len(taken)) if len(taken) < n else [])

    @property
    def name(self) -> str:
        return str(self.curriculum.name)

    @property
    def ready(self) -> bool:
        """A curriculum proposes only after its first update; until then the environment starts no episode."""
        return self.curriculum.updates > 0

    def start(self, sim: Any, envs: np.ndarray, draw_seeds: Callable[[int], list[int]],
              drawn: Callable[[EnvConfig, int], Scenario | None] | None = None) -> tuple[list[int], list[Scenario]]:
        """The seeds and scenarios of the next episodes of slots ``envs`` (in slot order), each slot's config
        set on ``sim``. ``drawn(config, seed)`` gives a scenario drawn ahead, or None (it is built here).
        An episode whose agents cannot be placed apart (a crowded small room: `PlacementError`, for some
        seeds of such a config) is drawn again for the same config with the stream's next seed, up to
        `PLACEMENT_TRIES` times."""
        if len(self.sources) != sim.num_envs:
            self.sources = [None] * sim.num_envs
        proposals = self._next(len(envs))
        seeds = draw_seeds(len(envs))
        scenarios = []
        for j, (env, proposal) in enumerate(zip(envs, proposals)):
            sim.set_config(int(env), proposal.config)
            self.sources[int(env)] = proposal.source
            for attempt in range(PLACEMENT_TRIES):
                ahead = drawn(proposal.config, seeds[j]) if drawn is not None else None
                if ahead is not None:
                    scenarios.append(ahead)
                    break
                try:
                    scenarios.append(build_scenario(proposal.config, seeds[j], map_pool=sim.map_pool,
                                                    pedestrian_controller=sim.pedestrian_controller))
                    break
                except PlacementError:
                    if attempt == PLACEMENT_TRIES - 1:
                        raise
                    seeds[j] = draw_seeds(1)[0]
                    self.placement_redraws += 1
        return seeds, scenarios

    def finished(self, sim: Any, ended: np.ndarray, episodes: Mapping[str, np.ndarray]) -> None:
        """The robot episodes of slots ``ended`` ended; ``episodes`` holds, per ended slot, ``success``,
        ``collisions``, ``length`` and the PerfScore terms up to the first collision (``goal``, ``wall``,
        ``pedestrian``). Their PerfScore is the paper's episode PerfScore, summed up to the first collision
        (as the scoring episodes end there), also when training lets episodes go on after collisions: the
        gate and the fitness read it."""
        goal, wall, ped = episodes["goal"], episodes["wall"], episodes["pedestrian"]
        self.curriculum.observe([
            EpisodeOutcome(
                config=sim.configs[int(env)], source=self.sources[int(env)],
                perfscore=float(goal[j] + wall[j] + ped[j]), goal_term=float(goal[j]), wall_term=float(wall[j]),
                pedestrian_term=float(ped[j]), success=bool(episodes["success"][j]),
                collisions=int(episodes["collisions"][j]), length=int(episodes["length"][j]),
            )
            for j, env in enumerate(ended)
        ])

    def state_dict(self, sim: Any) -> dict[str, Any]:
        state = {"configs": [c.to_dict() for c in sim.configs], "sources": list(self.sources or [None] * sim.num_envs)}
        if self.queued:
            state["queued"] = {"configs": [p.config.to_dict() for p in self.queued],
                               "sources": [p.source for p in self.queued]}
        return state

    def checked_state(self, state: Mapping[str, Any], num_envs: int) -> tuple[list[EnvConfig], list[int | None], list[Proposal]]:
        """The saved slot configs and sources and the queued proposals, checked (one per environment, valid
        configs); a ValueError naming the key otherwise. Nothing changes."""
        configs, sources = _checked_configs(state["configs"], state["sources"], num_envs, "")
        queued = state.get("queued", {"configs": [], "sources": []})
        if not isinstance(queued, Mapping) or set(queued) != {"configs", "sources"}:
            raise ValueError("environment state: queued must be a table of configs and sources")
        if not isinstance(queued["configs"], list):
            raise ValueError("environment state: queued.configs must be a list of config tables")
        q_configs, q_sources = _checked_configs(queued["configs"], queued["sources"], len(queued["configs"]), "queued.")
        return configs, sources, [Proposal(c, s) for c, s in zip(q_configs, q_sources)]

    def load_state(self, sim: Any, checked: tuple[Sequence[EnvConfig], Sequence[int | None], Sequence[Proposal]]) -> None:
        """Set the slots' configs on ``sim``, their sources and the queued proposals, from `checked_state`."""
        configs, sources, queued = checked
        for env, config in enumerate(configs):
            sim.set_config(env, config)
        self.sources = list(sources)
        self.queued = list(queued)


def _checked_configs(configs: Any, sources: Any, n: int, prefix: str) -> tuple[list[EnvConfig], list[int | None]]:
    """``n`` config tables and their sources (integers or None), checked; a ValueError naming the key."""
    if not isinstance(configs, list) or len(configs) != n:
        raise ValueError(f"environment state: {prefix}configs must be a list of {n} config tables")
    if (not isinstance(sources, list) or len(sources) != n
            or any(s is not None and (isinstance(s, bool) or not isinstance(s, int)) for s in sources)):
        raise ValueError(f"environment state: {prefix}sources must be a list of {n} integers or None")
    try:
        return [EnvConfig.from_dict(c) for c in configs], list(sources)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"environment state: {prefix}configs: {exc}") from exc
