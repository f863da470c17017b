"""The PettingZoo face: PettingZoo's own checks, SuperSuit, determinism over long episodes, bad actions,
the infos' fixed layout."""

import types

import numpy as np
import pytest
import supersuit
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import marl_evo
from marl_evo import EnvConfig
from marl_evo.crowd_env import INFO_KEYS

SMALL = dict(pedestrian_number=4, lidar_beams=32)


@pytest.mark.parametrize("rooms", [0, 4])
@pytest.mark.parametrize("expose", ["robot", "all"])
def test_pettingzoo_api(rooms, expose):
    cfg = EnvConfig(room_number=rooms, **SMALL)
    parallel_api_test(marl_evo.parallel_env(cfg, expose=expose), num_cycles=100)
    api_test(parallel_to_aec(marl_evo.parallel_env(cfg, expose=expose)), num_cycles=40)
    parallel_seed_test(lambda: marl_evo.parallel_env(cfg, expose=expose))


def test_render_and_max_cycles():
    # no collision ends the episode early, and a goal is at least 4 m (20 steps) away
    cfg = EnvConfig(room_number=1, pedestrian_number=2, lidar_beams=16, end_on_collision=False)
    render_test(lambda render_mode=None: marl_evo.env(cfg, render_mode=render_mode))
    module = types.SimpleNamespace(
        parallel_env=lambda max_cycles=4: marl_evo.parallel_env(cfg, max_cycles=max_cycles),
        env=lambda max_cycles=4: marl_evo.env(cfg, max_cycles=max_cycles),
    )
    max_cycles_test(module)


def test_rgb_frame():
    env = marl_evo.parallel_env(EnvConfig(room_number=2, **SMALL), render_mode="rgb_array")
    env.reset(seed=3)
    env.step({"robot_0": np.array([1.0, 0.1], np.float32)})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # something is drawn


def _rollout(cfg, seed, steps, expose="robot"):
    env = marl_evo.parallel_env(cfg, expose=expose, max_cycles=steps)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [(obs, infos)]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: env.action_space(a).low + rng.random(2) * (env.action_space(a).high - env.action_space(a).low)
                   for a in env.agents}
        trace.append(env.step(actions))
    return trace


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("expose", ["robot", "all"])
def test_same_seed_same_episode_for_300_steps(expose):
    cfg = EnvConfig(room_number=2, pedestrian_number=6, lidar_beams=64, time_limit=60.0, end_on_collision=False)
    a = _rollout(cfg, 11, 300, expose)
    b = _rollout(cfg, 11, 300, expose)
    assert len(a) == 301
    assert _equal(a, b)
    c = _rollout(cfg, 12, 20, expose)
    assert not _equal(a[:21], c)


def test_bad_actions():
    env = marl_evo.parallel_env(EnvConfig(room_number=0, **SMALL), expose="all")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="must be finite"):
        env.step({"robot_0": [np.nan, 0.0]})
    with pytest.raises(ValueError, match="must be finite"):
        env.step({"robot_0": [1.0, np.inf]})
    with pytest.raises(ValueError, match=r"shape \(3,\); expected \(2,\)"):
        env.step({"robot_0": [1.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="unknown agent 'ped_99'"):
        env.step({"ped_99": [1.0, 0.0]})


def test_action_for_a_finished_agent_is_an_error():
    cfg = EnvConfig(room_number=0, **SMALL)
    env = marl_evo.parallel_env(cfg, expose="all", max_cycles=50)
    env.reset(seed=1)
    env.sim.state.goal[0, 1] = env.sim.state.pos[0, 1]  # ped_0 stands on its goal: it ends this step
    _, _, term, _, _ = env.step({a: [0.0, 0.0] for a in env.agents})
    assert term["ped_0"] and "ped_0" not in env.agents
    with pytest.raises(ValueError, match="finished agent 'ped_0'"):
        env.step({"ped_0": [1.0, 0.0]})


def test_out_of_range_actions_are_clipped():
    cfg = EnvConfig(room_number=0, pedestrian_number=0, lidar_beams=8)
    env = marl_evo.parallel_env(cfg)
    env.reset(seed=2)
    before = env.sim.state.pos[0, 0].copy()
    heading = env.sim.state.heading[0, 0]
    env.step({"robot_0": [100.0, 3.0]})
    moved = np.linalg.norm(env.sim.state.pos[0, 0] - before)
    assert moved <= cfg.robot_speed * cfg.dt + 1e-12
    turn = np.angle(np.exp(1j * (env.sim.state.heading[0, 0] - heading)))
    assert turn == pytest.approx(cfg.robot_max_turn)


def test_spaces_are_cached_and_documented_layout():
    cfg = EnvConfig(room_number=1, **SMALL)
    env = marl_evo.parallel_env(cfg, expose="all")
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
    assert env.possible_agents == ["robot_0", "ped_0", "ped_1", "ped_2", "ped_3"]
    assert env.observation_space("robot_0").shape == (32 + 5 + 7 * cfg.max_neighbours,)
    assert marl_evo.parallel_env(cfg, observation="ga3c").observation_space("robot_0").shape == (138,)
    obs, _ = env.reset(seed=5)
    state = env.state()
    assert state.shape == env.state_space.shape and env.state_space.contains(state)
    for agent, o in obs.items():
        assert env.observation_space(agent).contains(o)


def test_infos_carry_perfscore_terms_and_episode_score():
    cfg = EnvConfig(room_number=0, pedestrian_number=3, lidar_beams=8, end_on_collision=False)
    env = marl_evo.parallel_env(cfg, max_cycles=20)
    env.reset(seed=4)
    total, steps = 0.0, 0
    while env.agents:
        _, rew, _, _, infos = env.step({"robot_0": [1.0, 0.0]})
        info = infos["robot_0"]
        steps += 1
        terms = {t: info[f"term_{t}"] for t in ("goal", "wall", "pedestrian", "progress", "collision")}
        assert info["perfscore"] == pytest.approx(terms["goal"] + terms["wall"] + terms["pedestrian"])
        assert rew["robot_0"] == pytest.approx(info["perfscore"] + terms["progress"] + terms["collision"])
        total += info["perfscore"]
        assert info["episode_perfscore"] == pytest.approx(total)
        assert info["episode_steps"] == steps and info["episode_done"] == (not env.agents)
    assert steps <= 20 and info["episode_reached_goal"] == bool(env.sim.reached_ever[0, 0])


def _nearest_other(env, i: int) -> float:
    """Clearance from agent slot i to the nearest other present agent, from positions and radii."""
    s = env.sim.state
    present = np.flatnonzero(s.present[0])
    others = present[present != i]
    if not len(others):
        return np.inf
    gaps = np.hypot(*(s.pos[0, others] - s.pos[0, i]).T) - s.radius[0, others] - s.radius[0, i]
    return float(gaps.min())


@pytest.mark.parametrize("pedestrians", [0, 4])
@pytest.mark.parametrize("expose", ["robot", "all"])
def test_infos_have_one_fixed_layout(expose, pedestrians):
    """The same keys, each of one scalar type, for every agent at reset and at every step (what TorchRL
    builds its info spec from); the clearance at reset is computed as at a step; ``episode_done`` marks
    each agent's last step."""
    cfg = EnvConfig(room_number=1, pedestrian_number=pedestrians, lidar_beams=16, end_on_collision=False)
    env = marl_evo.parallel_env(cfg, expose=expose, max_cycles=60)
    rng = np.random.default_rng(8)
    _, infos = env.reset(seed=8)
    types = {k: type(v) for k, v in infos["robot_0"].items()}
    assert tuple(types) == INFO_KEYS
    assert types["seed"] is int and types["episode_done"] is bool and types["perfscore"] is float
    assert set(infos) == set(env.agents)
    ended, steps = set(), 0
    while True:
        for agent, info in infos.items():
            assert {k: type(v) for k, v in info.items()} == types, agent
            assert info["seed"] == 8 and info["episode_steps"] == steps and info["episode_done"] == (agent in ended)
            i = env._index[agent]
            assert info["clearance_dynamic"] == pytest.approx(_nearest_other(env, i), abs=1e-9)
        if not env.agents:
            break
        live = list(env.agents)
        actions = {a: env.action_space(a).low + rng.random(2) * (env.action_space(a).high - env.action_space(a).low)
                   for a in live}
        _, _, terms, truncs, infos = env.step(actions)
        steps += 1
        ended = {a for a in live if terms[a] or truncs[a]}
        assert set(infos) == set(live) and set(env.agents) == set(live) - ended
    assert "robot_0" in ended and 0 < steps <= 60


def test_supersuit_vector_env():
    """SuperSuit's vector env over the robot-only face: every info has the fixed keys, episodes restart."""
    cfg = EnvConfig(room_number=1, **SMALL)
    vec = supersuit.concat_vec_envs_v1(
        supersuit.pettingzoo_env_to_vec_env_v1(marl_evo.parallel_env(cfg, max_cycles=30)), 2, num_cpus=0,
        base_class="gymnasium",
    )
    obs, infos = vec.reset(seed=0)
    assert obs.shape == (2, *marl_evo.parallel_env(cfg).observation_space("robot_0").shape)
    assert [info["seed"] for info in infos] == [0, 1]
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(100):
        box = vec.action_space  # one env's space; the actions are stacked
        actions = box.low + rng.random((vec.num_envs, 2)) * (box.high - box.low)
        obs, rewards, terms, truncs, infos = vec.step(actions)
        assert obs.shape[0] == 2 and rewards.shape == (2,) and np.isfinite(rewards).all()
        for done, info in zip(terms | truncs, infos):
            # at an end SuperSuit merges the next episode's reset infos (and the last observation) in
            assert set(info) == set(INFO_KEYS) | ({"terminal_observation"} if done else set())
        ends += int((terms | truncs).sum())
    assert ends >= 4  # each of the two runs restarted at least twice (every 30 steps at the latest)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"expose": "pedestrians"}, "expose = 'pedestrians'"),
        ({"render_mode": "ascii"}, "render_mode = 'ascii'"),
        ({"observation": "image"}, "observation = 'image'"),
        ({"max_cycles": 0}, "max_cycles = 0"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        marl_evo.parallel_env(EnvConfig(**SMALL), **kwargs)


def test_config_from_toml(tmp_path):
    path = tmp_path / "env.toml"
    EnvConfig(room_number=1, **SMALL).to_toml(path)
    env = marl_evo.parallel_env(str(path))
    assert env.config.room_number == 1
