"""Batched GA3C-CADRL observation vectors (138 floats per observing agent).

Layout, per agent (see :mod:`marl_evo.policies.ga3c_cadrl`)::

    [0]      n, the number of other agents filled in (the LSTM sequence length)
    [1]      distance to goal
    [2]      heading minus bearing to goal, wrapped to (-pi, pi]
    [3]      preferred speed
    [4]      own radius
    [5+7k..] other agent k: p_along, p_across, v_along, v_across, its radius,
             own radius + its radius, centre distance - both radii

The conventions follow gym-collision-avoidance (mit-acl): ``GA3CCADRLPolicy`` /
``OtherAgentsStatesSensor`` for the other agents, ``Agent.get_ref`` and ``Dynamics.update_ego_frame``
for the ego frame:

* The ego frame is goal-aligned: ``along`` = unit vector from the agent to its goal, ``across`` =
  ``along`` turned +90 degrees, ``(-along_y, along_x)``. Feature 2 is ``heading - atan2(along)``,
  so a positive value means the agent points to the left of (counter-clockwise from) its goal.
* Other agents' positions are relative (``p_j - p_i``) and their velocities are absolute global-frame
  velocities, both projected onto (along, across); the observer's own velocity is not subtracted.
* Candidates are the present agents other than the observer whose *centre* distance is within
  ``horizon`` (``<=``). They are sorted farthest first by *surface* distance (centre distance minus
  both radii) rounded to 2 decimals, descending, ties broken by ascending ``p_across``, and the last
  ``max_others`` of that list (the closest) fill the slots in that order, so the closest agent is the
  last filled slot. This is ``GA3CCADRLPolicy.agents_to_ga3c_cadrl_state``, the state builder that
  shipped with the IROS'18 checkpoint; the later ``OtherAgentsStatesSensor`` ("closest_last") differs
  only in which of several agents tied at the cut-off distance it keeps. Feature 6 is not rounded.
* Where the agent sits on its goal (distance <= 1e-8) the goal axis is undefined; the agent's heading
  is used as ``along`` instead, which makes feature 2 zero. (Upstream would use a zero axis there.)
* The wrap is to (-pi, pi] (upstream's ``wrap`` gives [-pi, pi); they differ only at exactly pi).

Everything is vectorised over environments and agents (one sort over each row's N candidates).
"""

from __future__ import annotations

import numpy as np

__all__ = ["GA3C_MAX_OTHERS", "GA3C_OBS_SIZE", "ga3c_observation"]

GA3C_MAX_OTHERS = 19
GA3C_OTHER_SIZE = 7
GA3C_OBS_SIZE = 5 + GA3C_MAX_OTHERS * GA3C_OTHER_SIZE  # 138
_AT_GOAL = 1e-8


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def ga3c_observation(
    pos: np.ndarray,
    vel: np.ndarray,
    heading: np.ndarray,
    radius: np.ndarray,
    v_pref: np.ndarray,
    goal: np.ndarray,
    present: np.ndarray,
    observers: np.ndarray | None = None,
    max_others: int = GA3C_MAX_OTHERS,
    horizon: float = np.inf,
) -> np.ndarray:
    """GA3C-CADRL input vectors [E, N, 138] (float32) for every agent of E environments of N slots.

    ``pos``, ``vel``, ``goal``: [E, N, 2] global frame; ``heading``, ``radius``, ``v_pref``: [E, N];
    ``present``: [E, N] bool, which slots hold an agent. ``observers`` [E, N] bool (default:
    ``present``) selects the rows to fill; other rows, and absent agents' rows, are zero.
    ``max_others`` (<= 19) caps the filled slots; ``horizon`` is the sensing range on centre distance.
    """
    if not 0 <= max_others <= GA3C_MAX_OTHERS:
        raise ValueError(f"max_others must be in 0..{GA3C_MAX_OTHERS}, got {max_others}")
    pos = np.asarray(pos, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    v_pref = np.asarray(v_pref, dtype=np.float64)
    present = np.asarray(present, dtype=bool)
    E, N = present.shape
    observers = present if observers is None else np.asarray(observers, dtype=bool) & present
    out = np.zeros((E, N, GA3C_OBS_SIZE), dtype=np.float32)
    if E == 0 or N == 0:
        return out
    # Only the observers' rows are computed (a robot-only batch costs one row per environment, not N);
    # every quantity below is the [E, N] / [E, N, N] one restricted to those rows, element for element.
    e_o, i_o = np.nonzero(observers)
    m = len(e_o)
    if m == 0:
        return out

    # Goal-aligned ego frame of every observer.
    own_pos = pos[e_o, i_o]  # [M, 2]
    own_heading = heading[e_o, i_o]
    own_radius = radius[e_o, i_o]
    to_goal = goal[e_o, i_o] - own_pos
    dist_goal = np.hypot(to_goal[..., 0], to_goal[..., 1])
    at_goal = dist_goal <= _AT_GOAL
    along = np.where(
        at_goal[..., None],
        np.stack([np.cos(own_heading), np.sin(own_heading)], -1),
        to_goal / np.where(at_goal, 1.0, dist_goal)[..., None],
    )
    across = np.stack([-along[..., 1], along[..., 0]], -1)
    heading_ego = np.where(at_goal, 0.0, _wrap(own_heading - np.arctan2(along[..., 1], along[..., 0])))

    # Pairwise ranking quantities, [M (observer), j (other agent of its environment)].
    dx = pos[e_o, :, 0] - own_pos[:, 0, None]
    dy = pos[e_o, :, 1] - own_pos[:, 1, None]
    centre = np.sqrt(dx * dx + dy * dy)
    p_across = dx * across[..., 0, None] + dy * across[..., 1, None]
    valid = present[e_o] & (np.arange(N)[None, :] != i_o[:, None]) & (centre <= horizon)
    surface = centre - own_radius[:, None] - radius[e_o]

    # Farthest first: descending rounded surface distance, then ascending p_across; invalid last.
    far_key = np.where(valid, -np.round(surface, 2), np.inf)
    order = np.lexsort((p_across, far_key), axis=-1)  # [M, N]
    # Keep the last (closest) k of each row's valid prefix.
    k = min(max_others, N)
    n_valid = valid.sum(-1)
    count = np.minimum(n_valid, k)
    slot = np.arange(k)
    rank = np.minimum((n_valid - count)[..., None] + slot, N - 1)
    sel = np.take_along_axis(order, rank, -1)  # [M, k] index of the agent in each slot
    filled = slot < count[..., None]

    # Features of the selected agents only, gathered by flat index into [E * N] per-agent arrays.
    flat = e_o[:, None] * N + sel

    def pick(a: np.ndarray) -> np.ndarray:
        return np.take(np.ascontiguousarray(a).ravel(), flat)

    rx = pick(pos[..., 0]) - own_pos[:, 0, None]  # [M, k]
    ry = pick(pos[..., 1]) - own_pos[:, 1, None]
    vx, vy = pick(vel[..., 0]), pick(vel[..., 1])
    ax, ay = along[..., 0, None], along[..., 1, None]  # across = (-ay, ax)
    r_i, r_j = own_radius[..., None], pick(radius)
    others = np.empty((m, k, GA3C_OTHER_SIZE))
    others[..., 0] = rx * ax + ry * ay
    others[..., 1] = ry * ax - rx * ay
    others[..., 2] = vx * ax + vy * ay
    others[..., 3] = vy * ax - vx * ay
    others[..., 4] = r_j
    others[..., 5] = r_i + r_j
    others[..., 6] = np.sqrt(rx * rx + ry * ry) - r_i - r_j
    others[~filled] = 0.0

    rows = np.zeros((m, GA3C_OBS_SIZE), dtype=np.float32)
    rows[:, 0] = count
    rows[:, 1] = dist_goal
    rows[:, 2] = heading_ego
    rows[:, 3] = v_pref[e_o, i_o]
    rows[:, 4] = own_radius
    rows[:, 5 : 5 + GA3C_OTHER_SIZE * k] = others.reshape(m, GA3C_OTHER_SIZE * k)
    out[e_o, i_o] = rows
    return out
