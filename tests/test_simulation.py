"""The batched core: batch invariance, physical invariants over many seeds, episode bookkeeping."""

import numpy as np
import pytest

from marl_evo import CrowdSimulation, EnvConfig, paper_ranges


def _actions(rng, sim):
    a = np.zeros((sim.num_envs, sim.num_agents, 2))
    a[..., 0] = rng.uniform(0, 1.0, a.shape[:2])
    a[..., 1] = rng.uniform(-0.6, 0.6, a.shape[:2])
    return a


def test_batched_equals_single_environments():
    ranges = paper_ranges()
    configs = [ranges.config_at(f).replace(lidar_beams=64, end_on_collision=False) for f in np.linspace(0, 1, 8)]
    seeds = list(range(100, 108))
    batched = CrowdSimulation(configs)
    batched.reset(seeds)
    singles = [CrowdSimulation(c) for c in configs]
    for sim, seed in zip(singles, seeds):
        sim.reset([seed])
    rngs = [np.random.default_rng(s) for s in seeds]
    for _ in range(60):
        per_env = [_actions(r, s) for r, s in zip(rngs, singles)]
        full = np.zeros((8, batched.num_agents, 2))
        for e, a in enumerate(per_env):
            full[e, : a.shape[1]] = a[0]
        rb = batched.step(full)
        obs_b = batched.observe(batched.external)
        for e, sim in enumerate(singles):
            r = sim.step(per_env[e])
            n = sim.num_agents
            assert np.array_equal(batched.state.pos[e, :n], sim.state.pos[0])
            assert np.array_equal(batched.state.heading[e, :n], sim.state.heading[0])
            assert np.array_equal(rb.score.reward[e, :n], r.score.reward[0])
            assert np.array_equal(rb.done[e, :n], r.done[0])
            assert np.array_equal(obs_b[e], sim.observe(sim.external)[0])


@pytest.mark.parametrize("rooms", [0, 2, 4])
def test_invariants_over_many_seeds(rooms):
    cfg = EnvConfig(room_number=rooms, pedestrian_number=12, pedestrian_policy=0.6, lidar_beams=32,
                    end_on_collision=False)
    sim = CrowdSimulation(cfg, 16)
    sim.reset(list(range(rooms * 100, rooms * 100 + 16)))
    rng = np.random.default_rng(rooms)
    maps = [s.map for s in sim.scenarios]
    for t in range(80):
        actions = _actions(rng, sim)
        actions[:, :, 0] *= 3.0  # push hard, also into walls
        sim.step(actions)
        s = sim.state
        for name in ("pos", "vel", "heading"):
            assert np.isfinite(getattr(s, name)).all()
        assert (s.static_clearance[s.present] >= 0.0).all(), "an agent ended a step inside a wall"
        if t % 20 == 0:
            for e, m in enumerate(maps):
                n = sim.scenarios[e].num_agents
                assert m.is_free(s.pos[e, :n], 0.0).all()
                assert (m.distance_to_walls(s.pos[e, :n]) - s.radius[e, :n] >= -1e-9).all()
        obs = sim.observe(sim.external)
        assert np.isfinite(obs).all()


def test_scripted_walkers_stay_in_free_space_with_clearance():
    cfg = EnvConfig(room_number=4, pedestrian_number=18, pedestrian_policy=0.8, pedestrian_speed=2.0,
                    lidar_beams=8, time_limit=60.0, end_on_collision=False)
    sim = CrowdSimulation(cfg, 6)
    sim.reset(list(range(6)))
    for _ in range(300):
        sim.step()
        peds = sim.state.present.copy()
        peds[:, 0] = False
        assert (sim.state.static_clearance[peds] >= 0.0).all()
        assert not sim.state.wall_contact[peds].any(), "a walker's planned path ran into a wall"


def test_episode_ends_at_goal_with_reward():
    cfg = EnvConfig(room_number=0, pedestrian_number=0, lidar_beams=8)
    sim = CrowdSimulation(cfg, robot_controller="straight")
    sim.reset([3])
    total = 0.0
    for _ in range(cfg.max_steps):
        r = sim.step()
        total += r.score.perfscore[0, 0]
        if r.done[0, 0]:
            break
    assert r.terminated[0, 0] and r.reached[0, 0] and not r.truncated[0, 0]
    assert total == pytest.approx(1.0)


def test_time_limit_truncates():
    cfg = EnvConfig(room_number=0, pedestrian_number=2, lidar_beams=8, time_limit=2.0)
    sim = CrowdSimulation(cfg)
    sim.reset([0])
    for _ in range(9):
        assert not sim.step().done[0].any()
    r = sim.step()
    assert r.truncated[0, 0] and not r.terminated[0, 0]
    assert r.truncated[0, 1:3].all()


def test_bad_input():
    with pytest.raises(ValueError, match="at least one config"):
        CrowdSimulation([])
    with pytest.raises(ValueError, match="share lidar_beams"):
        CrowdSimulation([EnvConfig(lidar_beams=8), EnvConfig(lidar_beams=16)])
    with pytest.raises(ValueError, match="unknown controller 'teleport'"):
        CrowdSimulation(EnvConfig(), robot_controller="teleport")
    with pytest.raises(ValueError, match="needs arguments"):
        CrowdSimulation(EnvConfig(), robot_controller="policy")
    sim = CrowdSimulation(EnvConfig(pedestrian_number=1, lidar_beams=8))
    sim.reset([0])
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((1, 5, 2)))
    bad = np.zeros((1, sim.num_agents, 2))
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        sim.step(bad)


def test_initial_heading_goal_points_goal_seekers_at_their_goals():
    cfg = EnvConfig(map_family="open", arena_size=12.0, pedestrian_number=3, lidar_beams=8,
                    goal_distance_min=8.0, goal_distance_max=10.0, initial_heading="goal")
    sim = CrowdSimulation(cfg, 4, pedestrian_controller="straight")
    sim.reset([0, 1, 2, 3])
    s = sim.state
    gap = s.goal - s.pos
    bearing = np.arctan2(gap[..., 1], gap[..., 0])
    assert np.allclose(np.angle(np.exp(1j * (s.heading - bearing)))[s.present], 0.0, atol=1e-12)
    assert s.n_walls.max() == 0  # the open plane has no walls
    random = CrowdSimulation(cfg.replace(initial_heading="random"), 4)
    random.reset([0, 1, 2, 3])
    gap = random.state.goal[:, 0] - random.state.pos[:, 0]
    assert not np.allclose(random.state.heading[:, 0], np.arctan2(gap[:, 1], gap[:, 0]))


@pytest.mark.parametrize("end", [True, False])
def test_collision_event_penalty_is_paid_once_per_event(end):
    """Over many seeds of a straight-driving robot in crowded rooms: the event penalty is charged exactly
    on the steps with a wall or pedestrian event, and with end_on_collision the first one ends the episode."""
    from marl_evo.config import PerfScoreConfig

    base = EnvConfig(room_number=2, pedestrian_number=8, lidar_beams=8, time_limit=20.0, end_on_collision=end)
    plain = CrowdSimulation(base, 6, robot_controller="straight")
    priced = CrowdSimulation(base.replace(reward=PerfScoreConfig(collision_event_penalty=4.0)), 6,
                             robot_controller="straight")
    events_seen = 0
    for seed0 in range(0, 24, 6):
        seeds = list(range(seed0, seed0 + 6))
        plain.reset(seeds)
        priced.reset(seeds)
        alive = np.ones(6, bool)
        for _ in range(100):
            a, b = plain.step(), priced.step()
            event = (b.wall_collision | b.pedestrian_collision)[:, 0]
            diff = b.score.collision[:, 0] - a.score.collision[:, 0]
            np.testing.assert_array_equal(diff, np.where(event & alive, -4.0, 0.0))
            np.testing.assert_array_equal(a.terminated, b.terminated)
            if end:
                assert (b.terminated[event & alive, 0]).all()
            events_seen += int((event & alive).sum())
            alive &= ~b.done[:, 0]
            if not alive.any():
                break
    assert events_seen > 0
