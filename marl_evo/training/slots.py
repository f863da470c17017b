"""Which episode each slot of a training batch runs next, when a curriculum decides.

`CrowdVecEnv` (the rsl-rl face) knows nothing of curricula: it asks the ``slots`` object it was given
for the next episodes of the slots whose episodes ended, and hands it the finished robot episodes. This
module is that object for a curriculum (`marl_evo.curriculum.Curriculum`): each slot whose episode ended
gets ``curriculum.propose(k)`` (slots in order, after the finished episodes went to
``curriculum.observe`` as `EpisodeOutcome`s), and the slots' configs and proposal sources are part of the
environment's state, so a run resumes exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.curriculum.base import EpisodeOutcome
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

    def __init__(self, curriculum: Any) -> None:
        self.curriculum = curriculum
        self.sources: list[int | None] = []
        self.placement_redraws = 0
        """Episodes drawn again because their agents could not be placed apart."""

    @property
    def name(self) -> str:
        return str(self.curriculum.name)

    @property
    def ready(self) -> bool:
        """A curriculum proposes only after its first update; until then the environment starts no episode."""
        return self.curriculum.updates > 0

    def start(self, sim: Any, envs: np.ndarray, draw_seeds: Callable[[int], list[int]]) -> tuple[list[int], list[Scenario]]:
        """The seeds and scenarios of the next episodes of slots ``envs`` (in slot order), each slot's config
        set on ``sim``. An episode whose agents cannot be placed apart (a crowded small room:
        `PlacementError`, for some seeds of such a config) is drawn again for the same config with the
        stream's next seed, up to `PLACEMENT_TRIES` times."""
        if len(self.sources) != sim.num_envs:
            self.sources = [None] * sim.num_envs
        proposals = self.curriculum.propose(len(envs))
        seeds = draw_seeds(len(envs))
        scenarios = []
        for j, (env, proposal) in enumerate(zip(envs, proposals)):
            sim.set_config(int(env), proposal.config)
            self.sources[int(env)] = proposal.source
            for attempt in range(PLACEMENT_TRIES):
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
        return {"configs": [c.to_dict() for c in sim.configs], "sources": list(self.sources or [None] * sim.num_envs)}

    def checked_state(self, state: Mapping[str, Any], num_envs: int) -> tuple[list[EnvConfig], list[int | None]]:
        """The saved slot configs and sources, checked (one per environment, valid configs); a ValueError
        naming the key otherwise. Nothing changes."""
        configs, sources = state["configs"], state["sources"]
        if not isinstance(configs, list) or len(configs) != num_envs:
            raise ValueError(f"environment state: configs must be a list of {num_envs} config tables")
        if (not isinstance(sources, list) or len(sources) != num_envs
                or any(s is not None and (isinstance(s, bool) or not isinstance(s, int)) for s in sources)):
            raise ValueError(f"environment state: sources must be a list of {num_envs} integers or None")
        try:
            return [EnvConfig.from_dict(c) for c in configs], list(sources)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"environment state: configs: {exc}") from exc

    def load_state(self, sim: Any, checked: tuple[Sequence[EnvConfig], Sequence[int | None]]) -> None:
        """Set the slots' configs on ``sim`` and their sources, from `checked_state`."""
        configs, sources = checked
        for env, config in enumerate(configs):
            sim.set_config(env, config)
        self.sources = list(sources)
