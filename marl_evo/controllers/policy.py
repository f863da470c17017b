"""A learned (or any callable) policy as a controller: it drives agents from their own observations."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from marl_evo.controllers.base import Controller, register_controller
from marl_evo.world.state import WorldState

PolicyFn = Callable[[np.ndarray], np.ndarray]
"""Maps observations [M, D] to actions [M, 2] (speed [m/s], heading change [rad])."""


@register_controller("policy")
class PolicyController(Controller):
    """Drives the masked agents with ``policy`` applied to their observations of kind ``observation``."""

    def __init__(self, policy: PolicyFn, observation: str = "full") -> None:
        if not callable(policy):
            raise ValueError(f"policy controller needs a callable policy, got {type(policy).__name__}")
        self.policy = policy
        self.observation = observation

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        actions = np.zeros(state.pos.shape)
        if obs is None or len(obs) == 0:
            return actions
        out = np.asarray(self.policy(obs), dtype=np.float64)
        if out.shape != (len(obs), 2):
            raise ValueError(f"policy returned actions of shape {out.shape}; expected ({len(obs)}, 2)")
        actions[mask] = out
        return actions
