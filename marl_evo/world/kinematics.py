"""Unicycle kinematics helpers shared by the world step and the controllers: angle wrapping, and the
action that moves an agent at a wanted velocity."""

from __future__ import annotations

import numpy as np

from marl_evo.world.state import WorldState


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def velocity_to_action(state: WorldState, velocity: np.ndarray) -> np.ndarray:
    """The action (speed, heading change) that moves each agent at ``velocity`` [E, N, 2] as far as its
    limits allow: it turns towards the velocity (at most ``max_turn``) and moves at its speed."""
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    target = np.where(speed > 1e-12, np.arctan2(velocity[..., 1], velocity[..., 0]), state.heading)
    turn = np.clip(wrap_angle(target - state.heading), -state.max_turn, state.max_turn)
    return np.stack([np.minimum(speed, state.v_max), turn], axis=-1)
