"""The PettingZoo face of the simulation: `CrowdNavParallelEnv`, `parallel_env` and `env` (AEC)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from marl_evo.config import EnvConfig
from marl_evo.controllers.base import Controller
from marl_evo.render.episode import EpisodeRecorder
from marl_evo.sensors.observation import OBSERVATION_KINDS, FullLayout, reads_memory
from marl_evo.simulation import EXTERNAL, CrowdSimulation

ROBOT_NAME = "robot_0"
OBSERVATION_BOUND = 1e4
"""Bound of the unbounded observation entries (positions [m], velocities [m/s]): far beyond any map."""
STATE_FEATURES = 10  # per agent: x, y, cos, sin, vx, vy, goal x, goal y, radius, present
_STEP_TERMS = ("goal", "wall", "pedestrian", "progress", "collision")  # `StepScore.terms()`, in infos as term_*
INFO_KEYS = (
    "seed",
    "perfscore",
    *(f"term_{t}" for t in _STEP_TERMS),
    "clearance_static",
    "clearance_dynamic",
    "episode_perfscore",
    "episode_wall_collisions",
    "episode_pedestrian_collisions",
    "episode_reached_goal",
    "episode_steps",
    "episode_done",
)
"""The keys of every ``infos[agent]``, at reset and at every step: all scalars of one type each, so that
clients which build an info spec from the reset (TorchRL, vectorising wrappers) can read every step."""


def agent_names(num_pedestrians: int) -> list[str]:
    return [ROBOT_NAME] + [f"ped_{i}" for i in range(num_pedestrians)]


def _resolve_config(config: EnvConfig | str | Path | None) -> EnvConfig:
    if config is None:
        return EnvConfig()
    if isinstance(config, EnvConfig):
        return config
    if isinstance(config, (str, Path)):
        return EnvConfig.from_toml(config)
    raise ValueError(f"config must be an EnvConfig, a TOML path or None, got {type(config).__name__}")


class CrowdNavParallelEnv(ParallelEnv):
    """A robot navigating to its goal through a generated map among pedestrians; every one is an agent.

    **Agents.** ``robot_0`` and ``ped_0 .. ped_{n-1}`` (n = ``pedestrian_number``). With
    ``expose="robot"`` only the robot is a PettingZoo agent and the pedestrians are driven inside the
    env by their scripted controllers (the config's mix of linear, circle and random walkers). With
    ``expose="all"`` the caller acts for every agent and each pedestrian navigates to a goal of its own,
    drawn like the robot's.

    **Action space** (per agent): ``Box([0, -max_turn], [v_max, max_turn], float32)`` = (speed [m/s],
    heading change [rad]); the agent turns, then moves for one step of ``dt``. The robot's limits are
    ``robot_speed`` and ``robot_max_turn``; exposed pedestrians use ``pedestrian_speed`` and the same
    turn limit. Out-of-range values are clipped to the box; NaN, inf, a wrong shape, or a key that is not
    a live agent raise ``ValueError``. A live agent missing from the dict stands still.

    **Observation space** (per agent): ``observation="full"`` (default) is a float32 Box laid out as
    `marl_evo.sensors.observation` documents: 360 lidar ranges [m], the goal in the agent's frame,
    own speed / preferred speed / radius, and ``max_neighbours`` x 7 neighbour features (nearest
    first, masked). ``observation="full+memory"`` adds ``max_neighbours`` x 8 features of what the
    robot's tracks remember of the same neighbours (turn rate, turning points;
    `marl_evo.sensors.tracking`). ``observation="ga3c"`` is the published GA3C-CADRL 138-vector.

    **Rewards.** The per-step PerfScore (`marl_evo.reward`): +1 at the goal, -0.25 on touching a wall,
    -(1 - exp(c_d - 0.3)) when closer than 0.3 m to another agent, plus the configured progress shaping
    (0 by default).

    **Infos.** ``infos[agent]`` has the same flat keys (``INFO_KEYS``) at ``reset`` and at every step,
    each a scalar of one type: ``seed`` (int, the episode seed); ``perfscore`` and ``term_goal``,
    ``term_wall``, ``term_pedestrian``, ``term_progress``, ``term_collision`` (float, this step's
    PerfScore and its terms and the shaping terms; 0 at reset); ``clearance_static`` and
    ``clearance_dynamic`` (float [m], to the nearest wall and the nearest other agent; inf when there is
    none); the episode so far: ``episode_perfscore`` (float), ``episode_wall_collisions`` and
    ``episode_pedestrian_collisions`` (int, contacts entered), ``episode_reached_goal`` (bool),
    ``episode_steps`` (int); and ``episode_done`` (bool), True on the agent's last step, where the
    ``episode_*`` values are its episode summary. (SuperSuit's vector env writes the next episode's reset
    infos over those of an episode's last step; Gymnasium's vector envs and TorchRL keep them.)

    **Episode end.** An agent terminates at its goal, or at a collision when ``end_on_collision``; it is
    truncated at the time limit (``time_limit / dt`` steps) or after ``max_cycles`` steps. When the robot
    ends, the episode ends for every agent. Finished agents leave ``agents`` and stand still.

    **State.** ``state()`` is the global view, ``STATE_FEATURES`` floats per agent slot (position,
    heading as cos/sin, velocity, goal, radius, present), in ``possible_agents`` order.

    **Arguments.** ``config`` (EnvConfig, a TOML path, or None for the defaults), ``expose``,
    ``render_mode`` (None, "rgb_array", "human"), ``max_cycles`` (None: the config's time limit),
    ``observation`` ("full", "full+memory" or "ga3c"), ``controllers`` (controller instances by name, for pedestrian
    controllers that need arguments).

    **Version history.** v0: first release; infos flat with fixed keys (they had a nested ``terms`` dict
    and, at the end, an ``episode`` dict).
    """

    metadata = {
        "name": "marl_evo_crowdnav_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 5,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | str | Path | None = None,
        expose: Literal["robot", "all"] = "robot",
        render_mode: str | None = None,
        max_cycles: int | None = None,
        observation: Literal["full", "full+memory", "ga3c"] = "full",
        controllers: dict[str, Controller] | None = None,
    ) -> None:
        self.config = _resolve_config(config)
        if expose not in ("robot", "all"):
            raise ValueError(f"expose = {expose!r}: expected 'robot' or 'all'")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode = {render_mode!r}: expected None, 'rgb_array' or 'human'")
        if observation not in OBSERVATION_KINDS:
            raise ValueError(f"observation = {observation!r}: expected one of {list(OBSERVATION_KINDS)}")
        if max_cycles is not None and (not isinstance(max_cycles, int) or max_cycles < 1):
            raise ValueError(f"max_cycles = {max_cycles!r}: expected a positive integer or None")
        self.expose = expose
        self.render_mode = render_mode
        self.observation_kind = observation
        self.max_cycles = max_cycles if max_cycles is not None else self.config.max_steps
        self.sim = CrowdSimulation(
            self.config,
            controllers=controllers,
            robot_controller=EXTERNAL,
            pedestrian_controller=EXTERNAL if expose == "all" else None,
            track_neighbours=reads_memory(observation),
        )
        n_peds = self.config.pedestrian_number
        self._all_names = agent_names(n_peds)
        self.possible_agents = self._all_names if expose == "all" else [ROBOT_NAME]
        self._index = {name: i for i, name in enumerate(self._all_names)}
        self.agents: list[str] = []
        size = self.sim.observation_size(observation)
        low, high = self._observation_bounds(size)
        self._observation_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self._action_spaces = {a: self._make_action_space(a) for a in self.possible_agents}
        n_slots = 1 + n_peds
        self.state_space = spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (n_slots * STATE_FEATURES,), np.float32)
        self._seed_rng = np.random.default_rng()
        self._cycles = 0
        self._episode_seed = 0
        self._episode: dict[str, dict[str, float]] = {}
        self._recorder = None

    # ------------------------------------------------------------------ spaces
    def _observation_bounds(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        low = np.full(size, -OBSERVATION_BOUND, np.float32)
        high = np.full(size, OBSERVATION_BOUND, np.float32)
        if self.observation_kind != "ga3c":
            layout = FullLayout(self.config.lidar_beams, self.config.max_neighbours, reads_memory(self.observation_kind))
            low[layout.lidar], high[layout.lidar] = 0.0, self.config.lidar_range
            low[layout.self_state] = 0.0
        return low, high

    def _make_action_space(self, agent: str) -> spaces.Box:
        c = self.config
        v_max = c.robot_speed if agent == ROBOT_NAME else max(c.pedestrian_speed, 1e-6)
        t = c.robot_max_turn
        return spaces.Box(np.array([0.0, -t], np.float32), np.array([v_max, t], np.float32), dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
            episode_seed = int(seed)
        else:
            episode_seed = int(self._seed_rng.integers(2**31))
        self.sim.reset([episode_seed])
        self.agents = list(self.possible_agents)
        self._cycles = 0
        self._episode_seed = episode_seed
        self._episode = {a: {"perfscore": 0.0, "wall_collisions": 0, "pedestrian_collisions": 0} for a in self.agents}
        if self._recorder is not None or self.render_mode is not None:
            self._recorder = EpisodeRecorder(self.sim, env=0)
        obs = self._observations(self.agents)
        dynamic = self.sim.state.pair_clearance[0].min(axis=1)
        infos = {a: self._info(a, 0.0, None, float(dynamic[self._index[a]]), False) for a in self.agents}
        return obs, infos

    def _info(
        self, agent: str, perfscore: float, terms: dict[str, np.ndarray] | None, dynamic: float, done: bool
    ) -> dict[str, float | int | bool]:
        """``infos[agent]`` in the fixed layout of ``INFO_KEYS``; ``terms`` None: all zero (at reset)."""
        i = self._index[agent]
        ep = self._episode[agent]
        info: dict[str, float | int | bool] = {"seed": self._episode_seed, "perfscore": perfscore}
        for t in _STEP_TERMS:
            info[f"term_{t}"] = 0.0 if terms is None else float(terms[t][0, i])
        info["clearance_static"] = float(self.sim.state.static_clearance[0, i])
        info["clearance_dynamic"] = dynamic
        info["episode_perfscore"] = ep["perfscore"]
        info["episode_wall_collisions"] = ep["wall_collisions"]
        info["episode_pedestrian_collisions"] = ep["pedestrian_collisions"]
        info["episode_reached_goal"] = bool(self.sim.reached_ever[0, i])
        info["episode_steps"] = self._cycles
        info["episode_done"] = done
        return info

    def _slots(self, agents: list[str]) -> np.ndarray:
        mask = np.zeros((1, self.sim.num_agents), bool)
        mask[0, [self._index[a] for a in agents]] = True
        return mask

    def _observations(self, agents: list[str]) -> dict[str, np.ndarray]:
        if not agents:
            return {}
        obs = self.sim.observe(self._slots(agents), self.observation_kind)
        order = sorted(agents, key=self._index.__getitem__)  # np.nonzero order
        return {a: obs[k] for k, a in enumerate(order)}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        full = np.zeros((1, self.sim.num_agents, 2))
        live = set(self.agents)
        for agent, action in actions.items():
            if agent not in live:
                what = "finished" if agent in self._index else "unknown"
                raise ValueError(f"action for {what} agent {agent!r}; live agents: {self.agents}")
            a = np.asarray(action, dtype=np.float64)
            if a.shape != (2,):
                raise ValueError(f"action for {agent!r} has shape {a.shape}; expected (2,) = (speed, heading change)")
            if not np.isfinite(a).all():
                raise ValueError(f"action for {agent!r} is {a.tolist()}: actions must be finite")
            space = self._action_spaces[agent]
            full[0, self._index[agent]] = np.clip(a, space.low, space.high)
        result = self.sim.step(full)
        self._cycles += 1
        if self._recorder is not None:
            self._recorder.record()
        timeout = self._cycles >= self.max_cycles
        rewards, terms, truncs, perfscores = {}, {}, {}, {}
        score = result.score
        for agent in self.agents:
            i = self._index[agent]
            ep = self._episode[agent]
            perfscores[agent] = float(score.perfscore[0, i])
            ep["perfscore"] += perfscores[agent]
            ep["wall_collisions"] += int(result.wall_collision[0, i])
            ep["pedestrian_collisions"] += int(result.pedestrian_collision[0, i])
            rewards[agent] = float(score.reward[0, i])
            terms[agent] = bool(result.terminated[0, i])
            truncs[agent] = bool(result.truncated[0, i]) or (timeout and not terms[agent])
        if truncs.get(ROBOT_NAME) or terms.get(ROBOT_NAME) or timeout:
            for agent in self.agents:
                if not terms[agent]:
                    truncs[agent] = True
        step_terms = score.terms()
        infos = {
            a: self._info(a, perfscores[a], step_terms, float(result.dynamic_clearance[0, self._index[a]]),
                          terms[a] or truncs[a])
            for a in self.agents
        }
        obs = self._observations(self.agents)
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        s = self.sim.state
        n = len(self._all_names)
        out = np.zeros((n, STATE_FEATURES), np.float32)
        out[:, 0:2] = s.pos[0, :n]
        out[:, 2] = np.cos(s.heading[0, :n])
        out[:, 3] = np.sin(s.heading[0, :n])
        out[:, 4:6] = s.vel[0, :n]
        out[:, 6:8] = s.goal[0, :n]
        out[:, 8] = s.radius[0, :n]
        out[:, 9] = s.present[0, :n]
        out[~s.present[0, :n], :] = 0.0
        return out.reshape(-1)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._recorder is None:
            raise RuntimeError("render() before reset()")
        frame = self._recorder.frame()
        if self.render_mode == "rgb_array":
            return frame
        self._recorder.show(frame)
        return None

    def close(self) -> None:
        if self._recorder is not None:
            self._recorder.close()


def parallel_env(
    config: EnvConfig | str | Path | None = None,
    expose: Literal["robot", "all"] = "robot",
    render_mode: str | None = None,
    max_cycles: int | None = None,
    observation: Literal["full", "full+memory", "ga3c"] = "full",
    controllers: dict[str, Controller] | None = None,
) -> CrowdNavParallelEnv:
    """The crowd-navigation environment with the PettingZoo parallel API (see `CrowdNavParallelEnv`)."""
    return CrowdNavParallelEnv(config, expose, render_mode, max_cycles, observation, controllers)


def env(*args: Any, **kwargs: Any):
    """The same environment with the PettingZoo AEC API (through PettingZoo's converter); arguments as
    for `parallel_env`."""
    return parallel_to_aec(parallel_env(*args, **kwargs))
