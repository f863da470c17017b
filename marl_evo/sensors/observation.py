"""What an agent observes: lidar, its goal, itself and its neighbours, in its own frame.

The "full" observation of one agent is a float32 vector laid out as `FullLayout` says:

| slice | what |
| --- | --- |
| ``lidar`` (B) | ranges [m] of B beams, beam 0 straight ahead, counter-clockwise, capped at the lidar range |
| ``goal`` (2) | the goal's position in the agent's frame [m] (x ahead, y to the left) |
| ``self`` (3) | the agent's speed over the last step [m/s], its preferred speed [m/s], its radius [m] |
| ``neighbours`` (M x 7) | the M nearest other agents within lidar range, nearest (by clearance) first: relative position (2) and relative velocity (2) in the agent's frame, radius, clearance (surface distance), and 1 (0 in an empty slot, which is all zeros) |

The "full+memory" observation is the "full" one followed by ``memory`` (M x 8): for the same M slots,
in the same order, what the robot's tracks remember of each (its turn rate and the points where it was
seen to turn back; `marl_evo.sensors.tracking.memory_features`; zeros in an empty slot). The tracks are
kept by the simulation only where some observation of this kind is read.

The "ga3c" observation is the 138-vector of the published GA3C-CADRL network
(`marl_evo.sensors.ga3c`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_evo.controllers.base import TRACKED_KINDS
from marl_evo.sensors.ga3c import GA3C_OBS_SIZE, ga3c_observation
from marl_evo.sensors.tracking import MEMORY_FEATURES, memory_features
from marl_evo.world.geometry import lidar_scan
from marl_evo.world.state import WorldState

FULL_KINDS = ("full", "full+memory")
"""The kinds laid out as `FullLayout` says (lidar, goal, self, neighbours, and the memory block)."""
OBSERVATION_KINDS = (*FULL_KINDS, "ga3c")
NEIGHBOUR_FEATURES = 7


def reads_memory(kind: str | None) -> bool:
    """Whether observations of ``kind`` need the simulation to keep the robot's tracks."""
    return kind in TRACKED_KINDS


@dataclass(frozen=True)
class FullLayout:
    """Slices of the "full" observation vector."""

    lidar_beams: int
    max_neighbours: int
    memory: bool = False
    """The "full+memory" layout: the memory block after the neighbours."""

    @property
    def lidar(self) -> slice:
        return slice(0, self.lidar_beams)

    @property
    def goal(self) -> slice:
        return slice(self.lidar_beams, self.lidar_beams + 2)

    @property
    def self_state(self) -> slice:
        return slice(self.lidar_beams + 2, self.lidar_beams + 5)

    @property
    def neighbours(self) -> slice:
        start = self.lidar_beams + 5
        return slice(start, start + NEIGHBOUR_FEATURES * self.max_neighbours)

    @property
    def memory_block(self) -> slice:
        """The memory features (M x `MEMORY_FEATURES`); empty without ``memory``."""
        return slice(self.neighbours.stop, self.size)

    @property
    def size(self) -> int:
        per_slot = NEIGHBOUR_FEATURES + (MEMORY_FEATURES if self.memory else 0)
        return self.lidar_beams + 5 + per_slot * self.max_neighbours


def observation_size(kind: str, lidar_beams: int, max_neighbours: int) -> int:
    if kind in FULL_KINDS:
        return FullLayout(lidar_beams, max_neighbours, reads_memory(kind)).size
    if kind == "ga3c":
        return GA3C_OBS_SIZE
    raise ValueError(f"unknown observation kind {kind!r}; expected one of {OBSERVATION_KINDS}")


def to_frame(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """World-frame vectors [..., 2] rotated into frames of the given headings [...]."""
    c, s = np.cos(heading), np.sin(heading)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def observe(
    state: WorldState,
    observers: np.ndarray,
    kind: str,
    lidar_beams: int,
    lidar_range: float,
    max_neighbours: int,
) -> np.ndarray:
    """Observations of the agents in ``observers`` [E, N] (in ``np.nonzero`` order): [M, D] float32."""
    if kind == "ga3c":
        full = ga3c_observation(
            state.pos, state.vel, state.heading, state.radius, state.v_max, state.goal, state.present, observers
        )
        return full[observers]
    if kind not in FULL_KINDS:
        raise ValueError(f"unknown observation kind {kind!r}; expected one of {OBSERVATION_KINDS}")
    e_idx, i_idx = np.nonzero(observers)
    layout = FullLayout(lidar_beams, max_neighbours, reads_memory(kind))
    out = np.zeros((len(e_idx), layout.size), np.float32)
    if len(e_idx) == 0:
        return out
    ranges = lidar_scan(
        state.pos, state.heading, observers, state.walls, state.n_walls,
        state.pos, state.radius, state.present, lidar_beams, lidar_range,
    )
    out[:, layout.lidar] = ranges[e_idx, i_idx]
    heading = state.heading[e_idx, i_idx]
    pos = state.pos[e_idx, i_idx]
    out[:, layout.goal] = to_frame(state.goal[e_idx, i_idx] - pos, heading)
    vel = state.vel[e_idx, i_idx]
    out[:, layout.self_state] = np.stack(
        [np.hypot(vel[:, 0], vel[:, 1]), state.v_max[e_idx, i_idx], state.radius[e_idx, i_idx]], axis=1
    )
    if max_neighbours:
        feats, order = neighbour_features(state, e_idx, i_idx, lidar_range, max_neighbours)
        out[:, layout.neighbours] = feats.reshape(len(e_idx), -1)
        if layout.memory:
            k = order.shape[1]
            memory = np.zeros((len(e_idx), max_neighbours, MEMORY_FEATURES))
            memory[:, :k] = memory_features(state, e_idx, order, heading, pos)
            memory[feats[..., 6] == 0] = 0.0
            out[:, layout.memory_block] = memory.reshape(len(e_idx), -1)
    return out


def neighbour_features(
    state: WorldState, e_idx: np.ndarray, i_idx: np.ndarray, horizon: float, slots: int
) -> tuple[np.ndarray, np.ndarray]:
    """[M, slots, 7] features of each observer's nearest others within ``horizon`` (centre distance),
    and the agent index in each of the first min(slots, N) slots [M, k]."""
    clearance = state.pair_clearance[e_idx, i_idx]  # [M, N]; inf for itself and absent agents
    rel = state.pos[e_idx] - state.pos[e_idx, i_idx][:, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    key = np.where(dist <= horizon, clearance, np.inf)
    k = min(slots, key.shape[1])
    order = np.argsort(key, axis=1, kind="stable")[:, :k]
    rows = np.arange(len(e_idx))[:, None]
    valid = np.isfinite(key[rows, order])
    heading = state.heading[e_idx, i_idx][:, None]
    rel_pos = to_frame(rel[rows, order], heading)
    rel_vel = to_frame(state.vel[e_idx][rows, order] - state.vel[e_idx, i_idx][:, None, :], heading)
    feats = np.zeros((len(e_idx), slots, NEIGHBOUR_FEATURES))
    feats[:, :k, 0:2] = rel_pos
    feats[:, :k, 2:4] = rel_vel
    feats[:, :k, 4] = state.radius[e_idx][rows, order]
    feats[:, :k, 5] = np.where(valid, key[rows, order], 0.0)
    feats[:, :k, 6] = 1.0
    feats[:, :k][~valid] = 0.0
    return feats, order
