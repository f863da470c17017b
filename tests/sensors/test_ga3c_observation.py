"""The batched GA3C-CADRL observation builder: hand-worked numbers, ordering, truncation, horizon."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_evo.sensors.ga3c import GA3C_OBS_SIZE, ga3c_observation


def _scene(pos, vel, heading, radius, v_pref, goal, present=None):
    """Wrap one environment's per-agent lists as [1, N, ...] arrays."""
    n = len(pos)
    return {
        "pos": np.array([pos], float),
        "vel": np.array([vel], float),
        "heading": np.array([heading], float),
        "radius": np.array([radius], float),
        "v_pref": np.array([v_pref], float),
        "goal": np.array([goal], float),
        "present": np.ones((1, n), bool) if present is None else np.array([present], bool),
    }


def _per_agent_reference(s: dict, e: int, i: int, max_others: int, horizon: float) -> np.ndarray:
    """One agent's vector, written the way gym-collision-avoidance's sensor loops over agents."""
    pos, vel, rad = s["pos"][e], s["vel"][e], s["radius"][e]
    to_goal = s["goal"][e, i] - pos[i]
    d_goal = math.hypot(*to_goal)
    h = s["heading"][e, i]
    prll = to_goal / d_goal if d_goal > 1e-8 else np.array([math.cos(h), math.sin(h)])
    orth = np.array([-prll[1], prll[0]])
    crit = []
    for j in range(len(pos)):
        if j == i or not s["present"][e, j]:
            continue
        rel = pos[j] - pos[i]
        centre = math.hypot(*rel)
        if centre > horizon:
            continue
        crit.append((j, round(centre - rad[i] - rad[j], 2), float(rel @ orth)))
    kept = sorted(crit, key=lambda c: (-c[1], c[2]))[len(crit) - min(max_others, len(crit)) :]
    out = np.zeros(GA3C_OBS_SIZE)
    hg = (h - math.atan2(prll[1], prll[0]) + math.pi) % (2 * math.pi) - math.pi
    out[:5] = [len(kept), d_goal, math.pi if hg == -math.pi else hg, s["v_pref"][e, i], rad[i]]
    for slot, (j, _, _) in enumerate(kept):
        rel = pos[j] - pos[i]
        out[5 + 7 * slot : 12 + 7 * slot] = [
            rel @ prll,
            rel @ orth,
            vel[j] @ prll,
            vel[j] @ orth,
            rad[j],
            rad[i] + rad[j],
            math.hypot(*rel) - rad[i] - rad[j],
        ]
    return out


def test_hand_computed_three_agents():
    s = _scene(
        pos=[(0, 0), (3, 0), (0, 1.5)],
        vel=[(0.5, 0), (0, -1), (1, 0)],
        heading=[0.0, -np.pi / 2, np.pi],
        radius=[0.5, 0.3, 0.4],
        v_pref=[1.2, 1.0, 0.8],
        goal=[(0, 4), (3, -4), (0, -2.5)],
    )
    obs = ga3c_observation(**s)
    assert obs.shape == (1, 3, 138) and obs.dtype == np.float32
    o = obs[0]
    # Agent 0: goal straight up, so along = (0, 1), across = (-1, 0); heading 0 is pi/2 right of the goal.
    np.testing.assert_allclose(o[0, :5], [2, 4.0, -np.pi / 2, 1.2, 0.5], atol=1e-6)
    # Farther first: agent 1 (centre 3.0, surface 3.0 - 0.8 = 2.2) at (3, 0) is 3 m to the right.
    np.testing.assert_allclose(o[0, 5:12], [0.0, -3.0, -1.0, 0.0, 0.3, 0.8, 2.2], atol=1e-6)
    # Then the closest, agent 2 (surface 1.5 - 0.9 = 0.6), 1.5 m ahead, moving +x = to the right.
    np.testing.assert_allclose(o[0, 12:19], [1.5, 0.0, 0.0, -1.0, 0.4, 0.9, 0.6], atol=1e-6)
    assert not o[0, 19:].any()
    # Agent 1: goal straight down, along = (0, -1), across = (1, 0), heading on the goal bearing.
    np.testing.assert_allclose(o[1, :5], [2, 4.0, 0.0, 1.0, 0.3], atol=1e-6)
    d12 = math.hypot(3, 1.5)
    np.testing.assert_allclose(o[1, 5:12], [-1.5, -3.0, 0.0, 1.0, 0.4, 0.7, d12 - 0.7], atol=1e-6)
    np.testing.assert_allclose(o[1, 12:19], [0.0, -3.0, 0.0, 0.5, 0.5, 0.8, 2.2], atol=1e-6)
    # Agent 2: heading pi, goal bearing -pi/2: pi - (-pi/2) = 3pi/2 wraps to -pi/2.
    np.testing.assert_allclose(o[2, :5], [2, 4.0, -np.pi / 2, 0.8, 0.4], atol=1e-6)


def test_matches_per_agent_reference_on_random_scenes():
    rng = np.random.default_rng(0)
    E, N = 6, 12
    s = {
        "pos": rng.uniform(-5, 5, (E, N, 2)),
        "vel": rng.normal(size=(E, N, 2)),
        "heading": rng.uniform(-4, 4, (E, N)),
        "radius": rng.uniform(0.2, 0.6, (E, N)),
        "v_pref": rng.uniform(0.5, 2.0, (E, N)),
        "goal": rng.uniform(-5, 5, (E, N, 2)),
        "present": rng.random((E, N)) > 0.2,
    }
    # Ties in rounded distance: agents on a grid with equal radii, one agent sitting on its goal.
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(3.0)), -1).reshape(-1, 2)
    s["pos"][0], s["radius"][0] = grid, 0.3
    s["goal"][0, 5] = s["pos"][0, 5]
    for max_others, horizon in ((19, np.inf), (4, np.inf), (19, 3.0), (3, 4.0)):
        obs = ga3c_observation(**s, max_others=max_others, horizon=horizon)
        for e in range(E):
            for i in range(N):
                expected = _per_agent_reference(s, e, i, max_others, horizon) if s["present"][e, i] else 0
                np.testing.assert_allclose(obs[e, i], expected, atol=1e-5, err_msg=f"{e=} {i=}")


def test_closest_is_last_filled_slot():
    rng = np.random.default_rng(1)
    E, N = 4, 15
    s = {
        "pos": rng.uniform(-6, 6, (E, N, 2)),
        "vel": np.zeros((E, N, 2)),
        "heading": np.zeros((E, N)),
        "radius": rng.uniform(0.2, 0.6, (E, N)),
        "v_pref": np.ones((E, N)),
        "goal": rng.uniform(-6, 6, (E, N, 2)),
        "present": np.ones((E, N), bool),
    }
    obs = ga3c_observation(**s)
    assert (obs[..., 0] == N - 1).all()
    surface = obs[..., 5 : 5 + 7 * (N - 1)].reshape(E, N, N - 1, 7)[..., 6]
    assert (np.diff(surface, axis=-1) <= 0.01).all()  # non-increasing up to the 2-decimal rounding
    d = np.linalg.norm(s["pos"][:, :, None] - s["pos"][:, None], axis=-1)
    d = d - s["radius"][:, :, None] - s["radius"][:, None]
    d[:, np.arange(N), np.arange(N)] = np.inf
    np.testing.assert_allclose(surface[..., -1], d.min(-1), atol=1e-5)


def test_max_others_keeps_the_closest():
    # Observer at the origin, goal along +x; eight others on the +y axis at 1, 2, ..., 8 m.
    n = 9
    pos = [(0, 0)] + [(0, k) for k in range(1, n)]
    s = _scene(
        pos=pos,
        vel=[(0, 0)] * n,
        heading=[0.0] * n,
        radius=[0.25] * n,
        v_pref=[1.0] * n,
        goal=[(5, 0)] + [(0, 0)] * (n - 1),
    )
    obs = ga3c_observation(**s, max_others=3)[0, 0]
    assert obs[0] == 3
    np.testing.assert_allclose(obs[5:26].reshape(3, 7)[:, 1], [3.0, 2.0, 1.0], atol=1e-6)  # across = +y
    assert not obs[26:].any()
    assert ga3c_observation(**s, max_others=0)[0, 0, 0] == 0
    with pytest.raises(ValueError):
        ga3c_observation(**s, max_others=20)


def test_more_agents_than_slots():
    rng = np.random.default_rng(2)
    N = 30
    s = {
        "pos": rng.uniform(-8, 8, (2, N, 2)),
        "vel": rng.normal(size=(2, N, 2)),
        "heading": np.zeros((2, N)),
        "radius": np.full((2, N), 0.3),
        "v_pref": np.ones((2, N)),
        "goal": np.zeros((2, N, 2)),
        "present": np.ones((2, N), bool),
    }
    obs = ga3c_observation(**s)
    assert obs.shape == (2, N, 138) and (obs[..., 0] == 19).all()
    assert (obs[..., 5:].reshape(2, N, 19, 7)[..., 4] == np.float32(0.3)).all()  # every slot filled


def test_horizon_on_centre_distance():
    # Other agent's centre exactly 5 m away (3-4-5); its surface is 4 m away.
    s = _scene(
        pos=[(0, 0), (3, 4)],
        vel=[(0, 0)] * 2,
        heading=[0.0, 0.0],
        radius=[0.5, 0.5],
        v_pref=[1.0, 1.0],
        goal=[(1, 0), (3, 5)],
    )
    assert ga3c_observation(**s, horizon=5.0)[0, 0, 0] == 1
    assert ga3c_observation(**s, horizon=4.99)[0, 0, 0] == 0
    assert not ga3c_observation(**s, horizon=4.99)[0, 0, 5:].any()


def test_padding_absent_agents_and_non_observers():
    s = _scene(
        pos=[(0, 0), (1, 0), (2, 0), (9, 9)],
        vel=[(1, 1)] * 4,
        heading=[0.0] * 4,
        radius=[0.3] * 4,
        v_pref=[1.0] * 4,
        goal=[(0, 5)] * 4,
        present=[True, True, True, False],
    )
    obs = ga3c_observation(**s)
    np.testing.assert_array_equal(obs[0, :3, 0], [2, 2, 2])  # the absent agent is never counted
    assert not obs[0, :3, 5 + 14 :].any()  # unused slots are zero
    assert not obs[0, 3].any()  # the absent agent's own row is zero
    observers = np.array([[False, True, False, True]])
    masked = ga3c_observation(**s, observers=observers)
    assert not masked[0, [0, 2, 3]].any()
    np.testing.assert_array_equal(masked[0, 1], obs[0, 1])


def test_agent_at_goal_uses_heading_axis():
    h = 0.3
    s = _scene(
        pos=[(1, 1), (2, 1)],
        vel=[(0, 0), (0, 1)],
        heading=[h, 0.0],
        radius=[0.5, 0.5],
        v_pref=[1.0, 1.0],
        goal=[(1, 1), (5, 5)],
    )
    o = ga3c_observation(**s)[0, 0]
    c, sn = math.cos(h), math.sin(h)
    np.testing.assert_allclose(o[:5], [1, 0.0, 0.0, 1.0, 0.5], atol=1e-7)
    np.testing.assert_allclose(o[5:12], [c, -sn, sn, c, 0.5, 1.0, 0.0], atol=1e-6)


def test_empty_batch():
    z2, z1 = np.zeros((0, 3, 2)), np.zeros((0, 3))
    assert ga3c_observation(z2, z2, z1, z1, z1, z2, z1.astype(bool)).shape == (0, 3, 138)
