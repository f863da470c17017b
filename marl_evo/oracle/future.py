"""The pedestrians' whole future, recorded by the batched core itself.

Scripted walkers (static, linear, circle, random walk) read only their own plan, position and step
counter (their random speeds come from the episode's counter-based stream), so what they do is fixed
by the episode as drawn, whatever the robot does. `record_futures` loads episodes into a
`WorldState`, holds the robot still and steps the core with the walkers' own controllers; the
positions it records are bit for bit those of any rollout of the same episodes.

Pedestrians driven by anything else (a policy, a classical reactive model, the caller) may react to
the robot: their future is not fixed and no ceiling exists. `check_scripted` says so, naming the
controller, instead of returning a wrong ceiling.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from marl_evo.controllers import make_controller
from marl_evo.world.core import load_scenario, step_world
from marl_evo.world.scenario import SCRIPTED_WALKERS, Scenario
from marl_evo.world.state import ROBOT, WorldState


class ReactivePedestrians(ValueError):
    """An episode's pedestrians may react to the robot, so its future is not fixed."""


@dataclass(frozen=True, eq=False)
class PedestrianFuture:
    """Every pedestrian's centre at steps 0..T of one episode, and the radii."""

    positions: np.ndarray  # [T + 1, P, 2]
    radius: np.ndarray  # [P]

    @property
    def steps(self) -> int:
        return self.positions.shape[0] - 1


def check_scripted(scenario: Scenario) -> None:
    """Raise `ReactivePedestrians` when a pedestrian of ``scenario`` is not a scripted walker."""
    for i, agent in enumerate(scenario.agents[1:], start=1):
        if agent.controller not in SCRIPTED_WALKERS:
            raise ReactivePedestrians(
                f"pedestrian {i} is driven by {agent.controller!r}, which may react to the robot: its future "
                f"depends on what the robot does, so no ceiling can be computed (the ceiling needs scripted "
                f"walkers: {sorted(SCRIPTED_WALKERS)})"
            )


def record_futures(scenarios: Sequence[Scenario], steps: int | None = None) -> list[PedestrianFuture]:
    """The pedestrians' positions over ``steps`` steps (default: each config's time limit) for every
    scenario, stepped together in one batch with the robot standing still."""
    if not scenarios:
        return []
    for scenario in scenarios:
        check_scripted(scenario)
    e = len(scenarios)
    n = max(s.num_agents for s in scenarios)
    k = max(1, max(len(s.map.walls) for s in scenarios))
    state = WorldState.zeros(e, n, k)
    for env, scenario in enumerate(scenarios):
        state = load_scenario(state, env, scenario)
    horizon = [scenario.config.max_steps if steps is None else int(steps) for scenario in scenarios]
    t_max = max(horizon)
    names = np.full((e, state.num_agents), "", dtype=object)
    for env, scenario in enumerate(scenarios):
        for i, agent in enumerate(scenario.agents[1:], start=1):
            names[env, i] = agent.controller
    controllers = {name: make_controller(name) for name in sorted(set(names.ravel()) - {""})}
    masks = {name: names == name for name in controllers}
    record = np.empty((t_max + 1, e, state.num_agents, 2))
    record[0] = state.pos
    for t in range(t_max):
        full = np.zeros((e, state.num_agents, 2))
        active = state.present & ~state.finished
        for name, ctrl in controllers.items():
            mask = masks[name] & active
            if mask.any():
                full[mask] = ctrl.act(state, mask, None)[mask]
        step_world(state, full)
        record[t + 1] = state.pos
    out = []
    for env, scenario in enumerate(scenarios):
        p = scenario.num_agents
        out.append(PedestrianFuture(
            positions=np.ascontiguousarray(record[: horizon[env] + 1, env, ROBOT + 1 : p]),
            radius=state.radius[env, ROBOT + 1 : p].copy(),
        ))
    return out
