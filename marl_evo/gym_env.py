"""The Gymnasium face: the robot as a single-agent env, pedestrians driven by their controllers.

Registered as ``marl_evo/CrowdNav-v0``: ``gymnasium.make("marl_evo/CrowdNav-v0", config=...)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.crowd_env import ROBOT_NAME, CrowdNavParallelEnv

ENV_ID = "marl_evo/CrowdNav-v0"


class CrowdNavEnv(gym.Env):
    """The robot of `CrowdNavParallelEnv` with ``expose="robot"``: same spaces, rewards and episode end.

    Observation: the robot's float32 Box ("full" or "ga3c" layout). Action: (speed, heading change),
    clipped to the box. Reward: per-step PerfScore plus the configured shaping. ``terminated`` at the
    goal (or at a collision when ``end_on_collision``); ``truncated`` at the time limit. Info: the robot's
    ``infos`` of `CrowdNavParallelEnv`, the same flat keys (``INFO_KEYS``) at reset and at every step, so
    vector envs can stack them.

    Version history: v0, first release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        config: EnvConfig | str | Path | None = None,
        render_mode: str | None = None,
        observation: Literal["full", "ga3c"] = "full",
    ) -> None:
        self._env = CrowdNavParallelEnv(config, expose="robot", render_mode=render_mode, observation=observation)
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space(ROBOT_NAME)
        self.action_space = self._env.action_space(ROBOT_NAME)

    @property
    def config(self) -> EnvConfig:
        return self._env.config

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        obs, infos = self._env.reset(seed=seed, options=options)
        return obs[ROBOT_NAME], infos[ROBOT_NAME]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, rew, term, trunc, info = self._env.step({ROBOT_NAME: action})
        return obs[ROBOT_NAME], rew[ROBOT_NAME], term[ROBOT_NAME], trunc[ROBOT_NAME], info[ROBOT_NAME]

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()


def register() -> None:
    """Register ``marl_evo/CrowdNav-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="marl_evo.gym_env:CrowdNavEnv")
