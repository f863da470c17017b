"""Speed-ups of the rollout loop's hot spots give the same numbers, bit for bit, as before.

The GA3C-CADRL observation now computes only the observers' rows, and the pedestrian start placement
tests every candidate against every placed disc in one array operation; the references below are the
previous implementations.
"""

from __future__ import annotations

import numpy as np
import pytest

from marl_evo.config import paper_ranges
from marl_evo.maps import generate_map
from marl_evo.sensors.ga3c import (
    _AT_GOAL,
    GA3C_MAX_OTHERS,
    GA3C_OBS_SIZE,
    GA3C_OTHER_SIZE,
    _wrap,
    ga3c_observation,
)
from marl_evo.world.scenario import PATH_MARGIN, _pedestrian_starts


def reference_ga3c_observation(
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
    """The implementation before rows were restricted to the observers (every row computed)."""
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

    # Goal-aligned ego frame of every agent.
    to_goal = goal - pos
    dist_goal = np.hypot(to_goal[..., 0], to_goal[..., 1])
    at_goal = dist_goal <= _AT_GOAL
    along = np.where(
        at_goal[..., None],
        np.stack([np.cos(heading), np.sin(heading)], -1),
        to_goal / np.where(at_goal, 1.0, dist_goal)[..., None],
    )
    across = np.stack([-along[..., 1], along[..., 0]], -1)
    heading_ego = np.where(at_goal, 0.0, _wrap(heading - np.arctan2(along[..., 1], along[..., 0])))

    # Pairwise ranking quantities, [E, i (observer), j (other)].
    dx = pos[:, None, :, 0] - pos[:, :, None, 0]
    dy = pos[:, None, :, 1] - pos[:, :, None, 1]
    centre = np.sqrt(dx * dx + dy * dy)
    p_across = dx * across[..., 0, None] + dy * across[..., 1, None]
    valid = present[:, None, :] & observers[:, :, None] & ~np.eye(N, dtype=bool)[None] & (centre <= horizon)
    surface = centre - radius[:, :, None] - radius[:, None, :]

    # Farthest first: descending rounded surface distance, then ascending p_across; invalid last.
    far_key = np.where(valid, -np.round(surface, 2), np.inf)
    order = np.lexsort((p_across, far_key), axis=-1)  # [E, N, N]
    # Keep the last (closest) k of each row's valid prefix.
    k = min(max_others, N)
    n_valid = valid.sum(-1)
    count = np.minimum(n_valid, k)
    slot = np.arange(k)
    rank = np.minimum((n_valid - count)[..., None] + slot, N - 1)
    sel = np.take_along_axis(order, rank, -1)  # [E, N, k] index of the agent in each slot
    filled = slot < count[..., None]

    # Features of the selected agents only, gathered by flat index into [E * N] per-agent arrays.
    flat = np.arange(E)[:, None, None] * N + sel

    def pick(a: np.ndarray) -> np.ndarray:
        return np.take(np.ascontiguousarray(a).ravel(), flat)

    rx = pick(pos[..., 0]) - pos[..., 0, None]  # [E, N, k]
    ry = pick(pos[..., 1]) - pos[..., 1, None]
    vx, vy = pick(vel[..., 0]), pick(vel[..., 1])
    ax, ay = along[..., 0, None], along[..., 1, None]  # across = (-ay, ax)
    r_i, r_j = radius[..., None], pick(radius)
    others = np.empty((E, N, k, GA3C_OTHER_SIZE))
    others[..., 0] = rx * ax + ry * ay
    others[..., 1] = ry * ax - rx * ay
    others[..., 2] = vx * ax + vy * ay
    others[..., 3] = vy * ax - vx * ay
    others[..., 4] = r_j
    others[..., 5] = r_i + r_j
    others[..., 6] = np.sqrt(rx * rx + ry * ry) - r_i - r_j
    others[~filled] = 0.0

    out[..., 0] = count
    out[..., 1] = dist_goal
    out[..., 2] = heading_ego
    out[..., 3] = v_pref
    out[..., 4] = radius
    out[..., 5 : 5 + GA3C_OTHER_SIZE * k] = others.reshape(E, N, GA3C_OTHER_SIZE * k)
    out[~observers] = 0.0
    return out


def reference_pedestrian_starts(world_map, radii, taken, rng):
    """The placement before it was vectorised over the placed discs."""
    n = len(radii)
    if n == 0:
        return np.zeros((0, 2))
    clearance = float(radii.max()) + PATH_MARGIN
    candidates = world_map.sample_free(rng, 4 * n + 8, clearance)
    used = np.zeros(len(candidates), bool)
    out = np.empty((n, 2))
    placed = list(taken)
    for i, r in enumerate(radii):
        ok = ~used
        for p, rp in placed:
            ok &= np.hypot(*(candidates - p).T) >= r + rp + 0.3
        pick = int(np.flatnonzero(ok)[0]) if ok.any() else int(np.flatnonzero(~used)[0] if (~used).any() else 0)
        used[pick] = True
        out[i] = candidates[pick]
        placed.append((out[i], float(r)))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_ga3c_observation_matches_the_full_computation(seed):
    rng = np.random.default_rng(seed)
    e, n = 5, 12
    pos = rng.uniform(-4, 4, (e, n, 2))
    pos[0, 3] = pos[0, 4]  # coincident agents and an agent on its goal
    vel = rng.normal(size=(e, n, 2))
    heading = rng.uniform(-np.pi, np.pi, (e, n))
    radius = np.round(rng.uniform(0.2, 0.5, (e, n)), 1)  # ties in the rounded surface distance
    v_pref = rng.uniform(0.5, 1.5, (e, n))
    goal = rng.uniform(-4, 4, (e, n, 2))
    goal[1, 2] = pos[1, 2]
    present = rng.random((e, n)) < 0.85
    for observers in (None, rng.random((e, n)) < 0.3, np.eye(e, n, dtype=bool)):
        for kwargs in ({}, {"max_others": 4}, {"horizon": 3.0}):
            args = (pos, vel, heading, radius, v_pref, goal, present, observers)
            new = ga3c_observation(*args, **kwargs)
            old = reference_ga3c_observation(*args, **kwargs)
            assert new.dtype == old.dtype and np.array_equal(new, old)


def test_pedestrian_starts_match_the_loop():
    ranges = paper_ranges()
    for k, config in enumerate([ranges.moderate(), ranges.hardest(), ranges.easiest()]):
        world_map = generate_map(config, k)
        for seed in range(10):
            rng = np.random.default_rng(seed)
            radii = rng.uniform(0.2, 0.5, 3 + 2 * seed)
            taken = [(world_map.sample_free(rng, 1, 0.6)[0], 0.5), (world_map.sample_free(rng, 1, 0.6)[0], 0.5)]
            a = _pedestrian_starts(world_map, radii, taken, np.random.default_rng(100 + seed))
            b = reference_pedestrian_starts(world_map, radii, taken, np.random.default_rng(100 + seed))
            assert np.array_equal(a, b)
