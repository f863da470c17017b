"""`CrowdSimulation`: the batched core with controllers, sensors, PerfScore and episode bookkeeping.

This is the one simulator of the package. The PettingZoo environment is it with one environment, the
rsl-rl VecEnv and the evaluation rollouts run it with many. Every environment slot has its own config
(so a curriculum can mix difficulties in one batch) and its own episode seed; the same (config, seed)
gives the same episode bit for bit whatever else shares the batch.

Agents whose controller is ``"external"`` take their actions from the caller of `step`; every other
agent is driven inside the simulation by its controller (scripted walkers, policies, baselines).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.controllers import Controller, make_controller
from marl_evo.reward import StepScore, perfscore_step
from marl_evo.sensors.observation import observation_size, observe
from marl_evo.sensors.tracking import update_tracks
from marl_evo.world.core import check_actions, load_scenario, step_world
from marl_evo.world.scenario import SCRIPTED_WALKERS, Scenario, build_scenario
from marl_evo.world.state import ROBOT, WorldState

EXTERNAL = "external"


@dataclass(frozen=True)
class StepResult:
    """What one step produced, for every agent slot [E, N]."""

    score: StepScore
    reached: np.ndarray
    wall_collision: np.ndarray  # entered contact with a wall this step (event)
    pedestrian_collision: np.ndarray  # entered overlap with another agent this step (event)
    dynamic_clearance: np.ndarray  # clearance to the nearest other agent
    terminated: np.ndarray
    truncated: np.ndarray

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class CrowdSimulation:
    """E environments stepping together.

    Args:
        configs: one config for every slot, or one per slot.
        num_envs: number of slots (with a single config).
        controllers: controller instances by name, for names the scenarios use that need arguments
            (e.g. ``{"policy": PolicyController(fn, "ga3c")}``); scripted ones are made on demand.
        robot_controller: name of the robot's controller ("external": the caller acts for it).
        pedestrian_controller: drive every pedestrian with this controller instead of the config's
            scripted mix ("external": the caller acts for them); such pedestrians get goals of their own.
        map_pool: draw each episode's map from this many cached maps per config (None: a new map each).
        track_neighbours: keep the robot's tracks of the other agents (`marl_evo.sensors.tracking`) for
            a caller that reads "full+memory" observations; they are kept anyway as soon as a controller
            of the simulation reads them (`Controller.reads_tracks`), and cost nothing otherwise.
    """

    def __init__(
        self,
        configs: EnvConfig | Sequence[EnvConfig],
        num_envs: int | None = None,
        *,
        controllers: Mapping[str, Controller] | None = None,
        robot_controller: str = EXTERNAL,
        pedestrian_controller: str | None = None,
        map_pool: int | None = None,
        track_neighbours: bool = False,
    ) -> None:
        if isinstance(configs, EnvConfig):
            configs = [configs] * (1 if num_envs is None else num_envs)
        elif num_envs is not None and num_envs != len(configs):
            raise ValueError(f"num_envs = {num_envs} but {len(configs)} configs were given")
        if len(configs) == 0:
            raise ValueError("CrowdSimulation needs at least one config")
        self.configs: list[EnvConfig] = list(configs)
        first = self.configs[0]
        for c in self.configs[1:]:
            for name in ("lidar_beams", "lidar_range", "max_neighbours"):
                if getattr(c, name) != getattr(first, name):
                    raise ValueError(f"all configs of one batch must share {name}: {getattr(c, name)} != {getattr(first, name)}")
        self.lidar_beams, self.lidar_range, self.max_neighbours = first.lidar_beams, first.lidar_range, first.max_neighbours
        self.robot_controller = robot_controller
        self.pedestrian_controller = pedestrian_controller
        self.map_pool = map_pool
        self.tracking = bool(track_neighbours)
        self._controllers: dict[str, Controller] = dict(controllers or {})
        for name in {robot_controller, pedestrian_controller} - {None, EXTERNAL}:
            self._controller(name)  # fail early on an unknown name
        e = len(self.configs)
        n_max = 1 + max(c.pedestrian_number for c in self.configs)
        self.state = WorldState.zeros(e, n_max, 1)
        self.controller_names: list[list[str]] = [[] for _ in range(e)]
        self.scenarios: list[Scenario | None] = [None] * e
        self._controller_id = np.full((e, n_max), -2, np.int64)  # -1 external, -2 none
        self._order: list[str] = []
        self.has_goal = np.zeros((e, n_max), bool)
        self.prev_goal_distance = np.zeros((e, n_max))
        self.in_wall_contact = np.zeros((e, n_max), bool)
        self.in_overlap = np.zeros((e, n_max), bool)
        self.reached_ever = np.zeros((e, n_max), bool)
        self._refresh_parameters()

    # ------------------------------------------------------------------ set-up
    @property
    def num_envs(self) -> int:
        return len(self.configs)

    @property
    def num_agents(self) -> int:
        return self.state.num_agents

    def observation_size(self, kind: str = "full") -> int:
        return observation_size(kind, self.lidar_beams, self.max_neighbours)

    def set_config(self, env: int, config: EnvConfig) -> None:
        """Use ``config`` for the next episodes of slot ``env``."""
        for name in ("lidar_beams", "lidar_range", "max_neighbours"):
            if getattr(config, name) != getattr(self, name):
                raise ValueError(f"config {name} = {getattr(config, name)} differs from the batch's {getattr(self, name)}")
        self.configs[env] = config
        self._refresh_parameters()

    def _refresh_parameters(self) -> None:
        c = self.configs
        self._goal_tolerance = np.array([x.goal_tolerance for x in c])
        self._max_steps = np.array([x.max_steps for x in c])
        self._end_on_collision = np.array([x.end_on_collision for x in c])
        self._reward = {
            "goal": np.array([x.reward.goal for x in c])[:, None],
            "wall_penalty": np.array([x.reward.wall_penalty for x in c])[:, None],
            "pedestrian_distance": np.array([x.reward.pedestrian_distance for x in c])[:, None],
            "progress_weight": np.array([x.reward.progress_weight for x in c])[:, None],
            "collision_penalty": np.array([x.reward.collision_penalty for x in c])[:, None],
            "collision_event_penalty": np.array([x.reward.collision_event_penalty for x in c])[:, None],
        }

    def _controller(self, name: str) -> Controller:
        if name not in self._controllers:
            try:
                self._controllers[name] = make_controller(name)
            except TypeError:
                raise ValueError(
                    f"controller {name!r} needs arguments: pass an instance in controllers={{{name!r}: ...}}"
                ) from None
        ctrl = self._controllers[name]
        self.tracking |= ctrl.reads_tracks
        return ctrl

    def _grow_bookkeeping(self) -> None:
        n = self.state.num_agents
        for attr, fill in (
            ("_controller_id", -2),
            ("has_goal", False),
            ("prev_goal_distance", 0.0),
            ("in_wall_contact", False),
            ("in_overlap", False),
            ("reached_ever", False),
        ):
            old = getattr(self, attr)
            if old.shape[1] < n:
                new = np.full((old.shape[0], n), fill, old.dtype)
                new[:, : old.shape[1]] = old
                setattr(self, attr, new)

    def fit_agent_columns(self) -> None:
        """After the world state was replaced (a restored checkpoint whose slots' configs differ in
        pedestrian number): the per-agent controller table as wide as the world, which may be wider or
        narrower than the one the configs alone would build; the extra columns hold no agent."""
        n = self.state.num_agents
        ids = self._controller_id
        if ids.shape[1] > n:
            if (ids[:, n:] != -2).any():
                raise ValueError("environment state: the saved world has fewer agent columns than its episodes need")
            self._controller_id = ids[:, :n].copy()
        else:
            self._grow_bookkeeping()

    def reset(
        self,
        seeds: Sequence[int],
        envs: Sequence[int] | np.ndarray | None = None,
        map_indices: Sequence[int] | None = None,
        scenarios: Sequence[Scenario | None] | None = None,
    ) -> None:
        """Start new episodes in slots ``envs`` (default: all) with the given seeds; ``map_indices``
        (one per slot) picks each episode's cached map by number instead of drawing it. ``scenarios``
        (one per slot, or None) are those episodes already drawn (e.g. by a
        `marl_evo.world.prefetch.ScenarioPrefetcher`); a None entry is drawn here."""
        envs = np.arange(self.num_envs) if envs is None else np.asarray(envs, dtype=np.int64)
        if len(seeds) != len(envs):
            raise ValueError(f"{len(seeds)} seeds for {len(envs)} environments")
        if map_indices is not None and len(map_indices) != len(envs):
            raise ValueError(f"{len(map_indices)} map indices for {len(envs)} environments")
        if scenarios is not None and len(scenarios) != len(envs):
            raise ValueError(f"{len(scenarios)} scenarios for {len(envs)} environments")
        for j, (env, seed) in enumerate(zip(envs, seeds)):
            scenario = None if scenarios is None else scenarios[j]
            if scenario is not None and (scenario.seed != int(seed) or scenario.config != self.configs[env]):
                raise ValueError(f"scenario {j} is of seed {scenario.seed} or another config, not of slot {env}'s seed {seed}")
            if scenario is None:
                scenario = build_scenario(
                    self.configs[env], int(seed), pedestrian_controller=self.pedestrian_controller,
                    map_pool=self.map_pool, map_index=None if map_indices is None else int(map_indices[j]),
                )
            self.state = load_scenario(self.state, int(env), scenario)
            self._grow_bookkeeping()
            self.scenarios[env] = scenario
            names = [self.robot_controller] + [a.controller for a in scenario.agents[1:]]
            self.controller_names[env] = names
            self._controller_id[env] = -2
            for i, name in enumerate(names):
                if name == EXTERNAL:
                    self._controller_id[env, i] = -1
                else:
                    self._controller(name)
                    if name not in self._order:
                        self._order.append(name)
                    self._controller_id[env, i] = self._order.index(name)
                self.has_goal[env, i] = i == ROBOT or name not in SCRIPTED_WALKERS
        s = self.state
        self.has_goal[envs] &= s.present[envs]
        self.prev_goal_distance[envs] = np.hypot(*(s.goal[envs] - s.pos[envs]).transpose(2, 0, 1))
        self.in_wall_contact[envs] = False
        self.in_overlap[envs] = s.pair_clearance[envs].min(axis=2) < 0
        self.reached_ever[envs] = False
        loaded = [self.scenarios[env] for env in envs]
        for name in self._order:
            self._controllers[name].load_episodes(s, envs, loaded)

    # ------------------------------------------------------------------ stepping
    @property
    def external(self) -> np.ndarray:
        """[E, N] the agents the caller acts for."""
        return self._controller_id == -1

    def active(self) -> np.ndarray:
        """[E, N] agents that still act this episode."""
        return self.state.present & ~self.state.finished

    def observe(self, mask: np.ndarray, kind: str = "full") -> np.ndarray:
        """Observations [M, D] of the agents in ``mask`` (``np.nonzero`` order)."""
        return observe(self.state, mask, kind, self.lidar_beams, self.lidar_range, self.max_neighbours)

    def step(self, actions: np.ndarray | None = None) -> StepResult:
        """One step of every environment. ``actions`` [E, N, 2] for the external agents (others ignored)."""
        s = self.state
        shape = (self.num_envs, self.num_agents, 2)
        full = np.zeros(shape) if actions is None else check_actions(actions, shape).copy()
        active = self.active()
        for k, name in enumerate(self._order):
            mask = (self._controller_id == k) & active
            if not mask.any():
                continue
            ctrl = self._controllers[name]
            obs = self.observe(mask, ctrl.observation) if ctrl.observation else None
            full[mask] = ctrl.act(s, mask, obs)[mask]
        step_world(s, full)
        if self.tracking:
            update_tracks(s, self.lidar_range)

        goal_distance = np.hypot(s.goal[..., 0] - s.pos[..., 0], s.goal[..., 1] - s.pos[..., 1])
        goal_agent = self.has_goal & active
        reached = goal_agent & (goal_distance <= self._goal_tolerance[:, None])
        progress = np.where(goal_agent, self.prev_goal_distance - goal_distance, 0.0)
        self.prev_goal_distance = goal_distance
        dynamic = s.pair_clearance.min(axis=2)
        overlap = dynamic < 0
        wall_event = s.wall_contact & ~self.in_wall_contact & active
        ped_event = overlap & ~self.in_overlap & active
        score = perfscore_step(
            reached & ~self.reached_ever,
            s.wall_contact & active,
            np.where(active, dynamic, np.inf),
            progress,
            goal=self._reward["goal"],
            wall_penalty=self._reward["wall_penalty"],
            pedestrian_distance=self._reward["pedestrian_distance"],
            progress_weight=self._reward["progress_weight"],
            collision_penalty=self._reward["collision_penalty"],
            collision_event=wall_event | ped_event,
            collision_event_penalty=self._reward["collision_event_penalty"],
        )
        self.reached_ever |= reached
        self.in_wall_contact = s.wall_contact.copy()
        self.in_overlap = overlap
        collided = (s.wall_contact | overlap) & self._end_on_collision[:, None]
        terminated = goal_agent & (reached | collided)
        out_of_time = (s.step_count >= self._max_steps)[:, None] & active & ~terminated
        robot_done = terminated[:, ROBOT] | out_of_time[:, ROBOT]
        truncated = out_of_time | (robot_done[:, None] & active & ~terminated)  # the episode ends with the robot
        s.finished |= terminated | truncated
        return StepResult(score, reached, wall_event, ped_event, dynamic, terminated, truncated)
