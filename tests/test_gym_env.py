import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import marl_evo  # noqa: F401  (registers the env id)
from marl_evo import EnvConfig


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
