"""Action codes: what a policy's raw outputs mean as (speed [m/s], heading change [rad]).

Torch-free, so that the environment faces, the training config and the policies share one codec: a
``continuous`` policy gives two numbers in [-1, 1] (speed as a fraction of the preferred speed, mapped
from [-1, 1] to [0, 1], and the heading change as a fraction of the turn limit); a ``discrete`` one
gives the index of one of GA3C-CADRL's 11 actions.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ACTION_KINDS",
    "GA3C_ACTIONS",
    "decode_actions",
    "decode_continuous",
    "decode_discrete",
    "num_actions",
    "v_pref_from_observation",
]

#: The 11 discrete actions: (speed as a fraction of the preferred speed, heading change [rad]).
GA3C_ACTIONS: np.ndarray = np.array(
    [
        [1.0, -np.pi / 6],
        [1.0, -np.pi / 12],
        [1.0, 0.0],
        [1.0, np.pi / 12],
        [1.0, np.pi / 6],
        [0.5, -np.pi / 6],
        [0.5, 0.0],
        [0.5, np.pi / 6],
        [0.0, -np.pi / 6],
        [0.0, 0.0],
        [0.0, np.pi / 6],
    ],
    dtype=np.float64,
)
GA3C_ACTIONS.setflags(write=False)

ACTION_KINDS = ("continuous", "discrete")
NUM_GA3C_ACTIONS = len(GA3C_ACTIONS)


# ------------------------------------------------------------------------------------ action codes
def num_actions(kind: str) -> int:
    """rsl-rl's ``num_actions`` for an action kind."""
    if kind == "continuous":
        return 2
    if kind == "discrete":
        return 1
    raise ValueError(f"unknown action kind {kind!r}; expected one of {ACTION_KINDS}")


def decode_discrete(index: np.ndarray, v_pref: np.ndarray) -> np.ndarray:
    """(speed, heading change) [M, 2] for GA3C action indices [M] (rounded, clipped to 0..10)."""
    idx = np.clip(np.rint(np.asarray(index, dtype=np.float64)), 0, NUM_GA3C_ACTIONS - 1).astype(np.int64)
    out = GA3C_ACTIONS[idx].copy()
    out[:, 0] *= np.asarray(v_pref, dtype=np.float64)
    return out


def decode_continuous(raw: np.ndarray, v_pref: np.ndarray, max_turn: np.ndarray | float) -> np.ndarray:
    """(speed, heading change) [M, 2] for normalised actions [M, 2] in [-1, 1]^2 (clipped)."""
    a = np.clip(np.asarray(raw, dtype=np.float64), -1.0, 1.0)
    speed = np.asarray(v_pref, dtype=np.float64) * 0.5 * (a[:, 0] + 1.0)
    return np.stack([speed, np.asarray(max_turn, dtype=np.float64) * a[:, 1]], axis=1)


def decode_actions(raw: np.ndarray, kind: str, v_pref: np.ndarray, max_turn: np.ndarray | float) -> np.ndarray:
    """Raw policy outputs [M, num_actions(kind)] -> (speed [m/s], heading change [rad]) [M, 2]."""
    raw = np.asarray(raw)
    if kind == "discrete":
        return decode_discrete(raw.reshape(len(raw), -1)[:, 0], v_pref)
    if kind == "continuous":
        return decode_continuous(raw, v_pref, max_turn)
    raise ValueError(f"unknown action kind {kind!r}; expected one of {ACTION_KINDS}")


def v_pref_from_observation(obs: np.ndarray, kind: str, lidar_beams: int) -> np.ndarray:
    """The observing agents' preferred speeds, read from their own observations [M, D]."""
    if kind == "ga3c":
        return np.asarray(obs)[:, 3]
    return np.asarray(obs)[:, lidar_beams + 3]  # self block: speed, preferred speed, radius
