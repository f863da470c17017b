"""A crowd guard: replace an action that is predicted to run into another agent by the nearest one that is not.

The robot's action is held as a constant arc (the sampling MPC's model) and rolled out for ``horizon``
steps against the other agents as predicted: by the `predictive` planner's memory of the crowd
(`marl_evo.planning.predictive.CrowdMemory`, what the navigator hands in), or else at their last
velocities. If the disc stays ``margin`` clear of every predicted disc and of the walls, the action
passes unchanged. Otherwise every action of a grid (the MPC's speeds x turns) and the proposal itself
are rolled out the same way, and the one whose first predicted contact comes latest wins (no contact
within the horizon is latest of all), ties going to the action nearest the proposal (speed and turn
each as a fraction of the agent's limit). It sees what the MPC and the planner see: positions and last
velocities, and the memory built from them.
"""

from __future__ import annotations

import numpy as np

from marl_evo.world.geometry import segment_distance
from marl_evo.world.state import WorldState

__all__ = ["CROWD_HORIZON", "CROWD_MARGIN", "guard_crowd"]

CROWD_HORIZON = 8
"""Steps an action is rolled out for (1.6 s at the paper's 0.2 s step). Chosen on the validation set of
`docs/learning.md` with `wp+guard+crowd+policies/ppo_rooms.pt` among 5, 6, 8, 10 (`docs/navigation.md`)."""
CROWD_MARGIN = 0.05
"""Clearance [m] kept from the other agents' predicted discs."""
SPEEDS = (0.0, 0.25, 0.5, 0.75, 1.0)
TURNS = 7


def _first_contact(state: WorldState, e_idx: np.ndarray, n_idx: np.ndarray, speed: np.ndarray, turn: np.ndarray,
                   horizon: int, margin: float, pred: np.ndarray | None = None) -> np.ndarray:
    """[M, A] the first step (1..horizon) at which each held action (speed, turn) [M, A] brings the disc
    within ``margin`` of another agent's predicted disc or touches a wall; horizon + 1 where none.
    ``pred`` [M, H, N, 2]: the other agents' predicted centres (None: at their last velocities)."""
    m, a = speed.shape
    dt = state.dt[e_idx][:, None, None]
    t = np.arange(1, horizon + 1, dtype=np.float64)[None, None, :]
    heading = state.heading[e_idx, n_idx][:, None, None] + turn[..., None] * t  # [M, A, H]
    step = speed[..., None] * dt
    pos = state.pos[e_idx, n_idx]
    px = pos[:, 0, None, None] + np.cumsum(step * np.cos(heading), axis=2)
    py = pos[:, 1, None, None] + np.cumsum(step * np.sin(heading), axis=2)
    if pred is None:
        others_vel = np.where(state.finished[e_idx][..., None], 0.0, state.vel[e_idx])  # [M, N, 2]
        later = t[0, 0][None, :, None, None] * dt[..., None]  # [M, H, 1, 1]
        pred = state.pos[e_idx][:, None] + others_vel[:, None] * later  # [M, H, N, 2]
    gap = np.hypot(px[..., None] - pred[:, None, :, :, 0], py[..., None] - pred[:, None, :, :, 1])  # [M, A, H, N]
    clear = gap - state.radius[e_idx][:, None, None, :] - state.radius[e_idx, n_idx][:, None, None, None]
    other = state.present[e_idx].copy()
    other[np.arange(m), n_idx] = False
    hit = ((clear < margin) & other[:, None, None, :]).any(axis=3)  # [M, A, H]
    points = np.stack([px, py], axis=-1).reshape(m, a * horizon, 2)
    wall, _ = segment_distance(points, state.walls[e_idx], state.n_walls[e_idx])
    hit |= wall.reshape(m, a, horizon) < state.radius[e_idx, n_idx][:, None, None]
    return np.where(hit.any(axis=2), hit.argmax(axis=2) + 1, horizon + 1)


def guard_crowd(state: WorldState, e_idx: np.ndarray, n_idx: np.ndarray, speed: np.ndarray, turn: np.ndarray,
                horizon: int = CROWD_HORIZON, margin: float = CROWD_MARGIN,
                pred: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The guarded (speed, turn) [M] of agents (e_idx, n_idx) given their proposed ones (within limits);
    ``pred`` as `_first_contact`'s. The proposals are rolled out first, alone; the grid only for those
    predicted to make contact (the others pass unchanged, as they would among the grid's candidates)."""
    alone = _first_contact(state, e_idx, n_idx, speed[:, None], turn[:, None], horizon, margin, pred)[:, 0]
    risky = np.flatnonzero(alone <= horizon)
    if len(risky) == 0:
        return speed, turn
    speed, turn = speed.copy(), turn.copy()
    speed[risky], turn[risky] = _nearest_latest(state, e_idx[risky], n_idx[risky], speed[risky], turn[risky], horizon,
                                                margin, None if pred is None else pred[risky])
    return speed, turn


def _nearest_latest(state: WorldState, e_idx: np.ndarray, n_idx: np.ndarray, speed: np.ndarray, turn: np.ndarray,
                    horizon: int, margin: float, pred: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Among the proposal and the grid's actions, the one whose first predicted contact comes latest,
    nearest the proposal among ties (module docstring)."""
    v_max = state.v_max[e_idx, n_idx]
    max_turn = state.max_turn[e_idx, n_idx]
    sf, tf = np.meshgrid(np.asarray(SPEEDS), np.linspace(-1.0, 1.0, TURNS), indexing="ij")
    grid_v = v_max[:, None] * sf.ravel()[None, :]
    grid_t = max_turn[:, None] * tf.ravel()[None, :]
    cand_v = np.concatenate([speed[:, None], grid_v], axis=1)  # the proposal first
    cand_t = np.concatenate([turn[:, None], grid_t], axis=1)
    first = _first_contact(state, e_idx, n_idx, cand_v, cand_t, horizon, margin, pred)
    near = np.hypot((cand_v - speed[:, None]) / np.maximum(v_max[:, None], 1e-9),
                    (cand_t - turn[:, None]) / np.maximum(max_turn[:, None], 1e-9))
    score = first * 10.0 - near  # latest contact first; among equals the nearest (near < 10 always)
    best = np.where(first[:, 0] > horizon, 0, np.argmax(score, axis=1))  # 0: the proposal is clear after all
    rows = np.arange(len(e_idx))
    return cand_v[rows, best], cand_t[rows, best]

