import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import marl_evo  # noqa: F401  (registers the env id)
from marl_evo import EnvConfig
from marl_evo.crowd_env import INFO_KEYS


def test_check_env():
    env = gym.make("marl_evo/CrowdNav-v0", config=EnvConfig(room_number=2, pedestrian_number=3, lidar_beams=32))
    check_env(env.unwrapped)


def test_seeded_episodes_repeat():
    cfg = EnvConfig(room_number=1, pedestrian_number=3, lidar_beams=16)
    runs = []
    for _ in range(2):
        env = gym.make("marl_evo/CrowdNav-v0", config=cfg)
        obs, _ = env.reset(seed=9)
        env.action_space.seed(9)
        trace = [obs]
        for _ in range(30):
            obs, reward, term, trunc, _ = env.step(env.action_space.sample())
            trace.append(np.append(obs, reward))
            if term or trunc:
                break
        runs.append(np.concatenate(trace))
    assert np.array_equal(runs[0], runs[1])


def test_infos_keep_one_layout():
    """The robot's infos have the same keys and types at reset and at every step, down to the episode end."""
    env = gym.make("marl_evo/CrowdNav-v0", config=EnvConfig(room_number=1, pedestrian_number=3, lidar_beams=16))
    _, info = env.reset(seed=2)
    env.action_space.seed(2)
    types = {k: type(v) for k, v in info.items()}
    assert tuple(types) == INFO_KEYS
    for steps in range(1, 200):
        _, _, term, trunc, info = env.step(env.action_space.sample())
        assert {k: type(v) for k, v in info.items()} == types
        assert info["episode_steps"] == steps and info["episode_done"] == (term or trunc)
        if term or trunc:
            break
    assert info["episode_done"]
