"""`CrowdVecEnv`: the batched simulation as an rsl-rl `VecEnv` (one shared policy, many learning agents).

rsl-rl is single-agent, so the learning agents of every environment are flattened into its batch:
``num_envs`` = E (the robot alone in each of E environments) or E x (1 + P) (the robot and its P
pedestrians share the policy; the pedestrians then take actions from the caller and walk to goals
of their own). Row k of every tensor is agent ``k % (1 + P)`` of environment ``k // (1 + P)``
(robot first), and agents never leave the batch:

* the whole environment resets (a new episode, a fresh seed) when its robot's episode ends: at its
  goal, at a collision when ``end_on_collision``, or at the time limit; the robot and every learning
  pedestrian of that environment are reported done on that step (a time-out for those that did not
  terminate themselves);
* a learning pedestrian that reaches its goal (or collides, when ``end_on_collision``) is reported
  done (terminated) and gets a new goal at once, drawn 8-10 m away like its first; it keeps walking.

Observations come back as a `TensorDict` with two groups, ``"policy"`` and ``"critic"`` (the same
observation of kind "full", "full+memory" or "ga3c", float32). Rewards are the per-step PerfScore plus the configured
progress shaping (`marl_evo.reward`), float32 of shape (num_envs,). Actions are "continuous" (two
floats in [-1, 1]: speed = v_pref (a0 + 1) / 2, heading change = max_turn a1) or "discrete" (one
float, an index into `GA3C_ACTIONS`, speed scaled by the agent's preferred speed); see
`marl_evo.controllers.action_codes`.

``extras["time_outs"]`` marks truncations; ``extras["log"]`` holds, for the robot episodes that ended
in that step, one value per episode (the logger averages them over an iteration): success (goal
reached with no collision event), collision (any event), timeout, length [steps], the episode
PerfScore (``Episode/perfscore``: the step PerfScores summed over the whole episode) with its terms, and
the paper PerfScore (``Episode/paper_perfscore``: summed up to the robot's first collision, what the
paper's protocol and the curricula read). Episode seeds come from one root ``seed`` (a numpy Generator drawing seeds >= 2**31, so that
they never coincide with evaluation seeds 0, 1, ...), so a run is reproducible; `get_state` and
`set_state` capture everything needed to continue a run exactly.

With ``slots`` (for a curriculum, `marl_evo.training.slots.CurriculumSlots`), another object decides
the episode of every slot whose episode ended: the environment calls ``slots.start(sim, envs,
draw_seeds)`` for their seeds and scenarios (it may set the slots' configs on the simulation) and,
first, ``slots.finished(sim, ended, episodes)`` with the finished robot episodes (per ended slot:
success, collisions, length and the PerfScore terms up to the first collision). Its
``state_dict(sim)`` is part of `get_state` under its ``state_keys`` (checked by ``checked_state``
and restored by ``load_state``). Prefetching needs the configs of the upcoming episodes: slots that
know them ahead (``draws_ahead``, ``upcoming(n)``: a curriculum whose proposals do not depend on its
observations, such as the uniform one) have the scenarios of the next `SLOTS_AHEAD` episodes drawn in
the worker; for the others a config is known only when its episode starts, and prefetching is off. While ``slots.ready`` is false (a
curriculum before its first update) the environment starts no episode (observations are zeros) until
`reset` is called. The environment knows nothing of curricula.

With ``goal = "waypoint"`` the learning agents see the hierarchical navigator's current waypoint in
their observation's goal slots instead of their goal: a `WaypointNavigator` (the one that ``wp+SPEC``
builds at evaluation, with the observation kind and sensors of this batch) plans on every episode's map,
replans as it does at evaluation and builds the observations, every step for every environment.
Rewards, episode ends, the logged episodes and the finished episodes the slots object sees stay those of the real goal. A
policy trained so is evaluated as ``wp+RUN_DIR`` or ``wp+policies/NAME.pt``: it is then shown the same
waypoints. The navigator's plans and standing tracker are part of `get_state`, so such a run resumes
exactly too. The default ``goal = "goal"`` changes nothing.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from marl_evo.config import EnvConfig
from marl_evo.controllers.action_codes import ACTION_KINDS, decode_actions, num_actions
from marl_evo.controllers.policy import PolicyController
from marl_evo.planning.global_planner import prime, robot_plans_ahead
from marl_evo.planning.navigator import WaypointNavigator
from marl_evo.sensors.observation import OBSERVATION_KINDS, reads_memory
from marl_evo.simulation import EXTERNAL, CrowdSimulation
from marl_evo.world.placement import new_goal
from marl_evo.world.prefetch import CHUNK, ScenarioPrefetcher
from marl_evo.world.state import ROBOT

__all__ = ["GOAL_KINDS", "LOG_KEYS", "TRAINING_SEED_BASE", "CrowdVecEnv"]

TRAINING_SEED_BASE = 2**31
"""Training episode seeds lie in [2**31, 2**62): evaluation seeds below 2**31 are never trained on."""
FIRST_COLLISION_TERMS = ("first_goal", "first_wall", "first_pedestrian")
"""Accumulators of the PerfScore terms up to and including the step of the robot's first collision."""
SEED_BLOCK = 256
"""Episode seeds are drawn from the stream this many at a time."""
SLOTS_AHEAD = 128
"""With a curriculum that knows its next configs: the scenarios of this many upcoming episodes are being
drawn in the prefetcher's worker at any time."""
GOAL_KINDS = ("goal", "waypoint")
GUARD_KINDS = ("wall", "crowd")
"""The navigator's guards a training batch can act through (``guards``), in the order they are written."""
"""What the learning agents' observations hold as their goal: the goal itself, or the hierarchical
navigator's waypoint (as ``wp+SPEC`` shows a policy at evaluation)."""

LOG_KEYS = (
    "Episode/success",
    "Episode/collision",
    "Episode/timeout",
    "Episode/length",
    "Episode/perfscore",
    "Episode/paper_perfscore",
    "Episode/term_goal",
    "Episode/term_wall",
    "Episode/term_pedestrian",
    "Episode/term_progress",
    "Episode/term_collision",
)
_SIM_BOOKKEEPING = ("has_goal", "prev_goal_distance", "in_wall_contact", "in_overlap", "reached_ever")
_STATE_KEYS = frozenset(
    ("world", "sim", "episode_seeds", "respawns", "acc", "episode_length_buf", "seed_rng", "upcoming_seeds", "cfg")
)
_NAVIGATOR_KEYS = frozenset(("navigator", "observation"))
"""Extra state keys with ``goal = "waypoint"``: the navigator's plans and trackers, and the observation
they gave (observing again would advance them)."""


def _checked(saved: Any, current: dict[str, np.ndarray], num_envs: int | None, prefix: str) -> dict[str, np.ndarray]:
    """Copies of the saved arrays, each of the same name set, dtype and number of dimensions as the current
    ones (and ``num_envs`` rows, where given); a ValueError naming the key otherwise."""
    if not isinstance(saved, dict) or set(saved) != set(current):
        got = sorted(saved) if isinstance(saved, dict) else type(saved).__name__
        raise ValueError(f"environment state: {prefix or 'top level '}has keys {got}; expected {sorted(current)}")
    out = {}
    for k, now in current.items():
        v = saved[k]
        if (not isinstance(v, np.ndarray) or v.dtype != now.dtype or v.ndim != now.ndim
                or (num_envs is not None and v.shape[:1] != (num_envs,))):
            what = f"{v.dtype} array of shape {v.shape}" if isinstance(v, np.ndarray) else type(v).__name__
            raise ValueError(f"environment state: {prefix}{k} is a {what}; expected a {now.dtype} array of "
                             f"{now.ndim} dimension(s)" + (f", {num_envs} row(s)" if num_envs is not None else ""))
        out[k] = v.copy()
    return out


class CrowdVecEnv(VecEnv):
    """E crowd-navigation environments as one rsl-rl VecEnv.

    Args:
        config: one config for every environment, or one per environment (a curriculum may mix them;
            with ``learn_pedestrians`` all must have the same ``pedestrian_number``).
        num_envs: number of simulated environments E (with a single config).
        seed: root of the episode seed stream.
        observation: "full", "full+memory" or "ga3c".
        actions: "continuous" or "discrete".
        learn_pedestrians: the pedestrians are learning agents too (sharing the policy).
        map_pool: draw maps from this many cached maps per config (None: a new map every episode).
        device: where the returned tensors live (the simulation runs on the CPU).
        prefetch: draw the next episodes' scenarios ahead in a worker process
            (`marl_evo.world.prefetch`); needs a map pool, and one config for every environment or
            ``slots`` that know their next episodes' configs ahead (``slots.draws_ahead``: a curriculum
            whose proposals do not depend on its observations); else it is off. It changes no episode,
            only where the scenarios are drawn.
        slots: decides each slot's next episode and sees every finished robot episode (module
            docstring; `marl_evo.training.slots.CurriculumSlots` for a curriculum); ``config`` then gives
            the batch's fixed parameters (sensors, time limit) and the configs until the first `reset`.
            Not with ``learn_pedestrians`` (the number of learning agents would change with the
            pedestrian number).
        goal: "goal" (the default) or "waypoint": the learning agents' observations hold the
            hierarchical navigator's waypoint as their goal (module docstring).
        guards: with ``goal = "waypoint"``, the navigator's guards that act on the learners' actions
            before every step, as ``wp+guard+`` ("wall") and ``wp+crowd+`` ("crowd") do at evaluation
            (`marl_evo.planning.navigator`): the policy learns inside the guards it is tested with.
    """

    def __init__(
        self,
        config: EnvConfig | Sequence[EnvConfig],
        num_envs: int | None = None,
        *,
        seed: int = 0,
        observation: str = "full",
        actions: str = "continuous",
        learn_pedestrians: bool = False,
        map_pool: int | None = 64,
        device: str = "cpu",
        prefetch: bool = False,
        slots: Any = None,
        goal: str = "goal",
        guards: Sequence[str] = (),
    ) -> None:
        if goal not in GOAL_KINDS:
            raise ValueError(f"goal = {goal!r}: expected one of {GOAL_KINDS}")
        guards = tuple(guards)
        if any(g not in GUARD_KINDS for g in guards) or len(set(guards)) != len(guards):
            raise ValueError(f"guards = {list(guards)}: expected distinct names among {list(GUARD_KINDS)}")
        if guards and goal != "waypoint":
            raise ValueError(f"guards = {list(guards)} need goal = 'waypoint' (the navigator's guards)")
        self.guards = tuple(g for g in GUARD_KINDS if g in guards)
        if observation not in OBSERVATION_KINDS:
            raise ValueError(f"observation = {observation!r}: expected one of {OBSERVATION_KINDS}")
        if actions not in ACTION_KINDS:
            raise ValueError(f"actions = {actions!r}: expected one of {ACTION_KINDS}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed = {seed!r}: expected a non-negative integer")
        configs = [config] * (num_envs or 1) if isinstance(config, EnvConfig) else list(config)
        if num_envs is not None and len(configs) != num_envs:
            raise ValueError(f"num_envs = {num_envs} but {len(configs)} configs were given")
        if learn_pedestrians and len({c.pedestrian_number for c in configs}) > 1:
            raise ValueError(
                "learn_pedestrians needs the same pedestrian_number in every config (agents never leave the "
                f"batch); got {sorted({c.pedestrian_number for c in configs})}"
            )
        if slots is not None and learn_pedestrians:
            raise ValueError("learn_pedestrians cannot be used with a curriculum: the curriculum sets "
                             "pedestrian_number, and learning agents never leave the batch")
        self.slots = slots
        self.observation = observation
        self.actions = actions
        self.learn_pedestrians = bool(learn_pedestrians)
        self.seed = int(seed)
        self.device = device
        self.sim = CrowdSimulation(
            configs,
            robot_controller=EXTERNAL,
            pedestrian_controller=EXTERNAL if learn_pedestrians else None,
            map_pool=map_pool,
            track_neighbours=reads_memory(observation),
        )
        e = self.sim.num_envs
        self.agents_per_env = 1 + (configs[0].pedestrian_number if learn_pedestrians else 0)
        self.num_envs = e * self.agents_per_env
        self.num_actions = num_actions(actions)
        self.max_episode_length = max(c.max_steps for c in configs)
        self.num_obs = self.sim.observation_size(observation)
        self.cfg = {
            "observation": observation,
            "actions": actions,
            "learn_pedestrians": self.learn_pedestrians,
            "num_sim_envs": e,
            "map_pool": map_pool,
            "seed": self.seed,
        }
        if slots is not None:
            self.cfg["curriculum"] = str(slots.name)
        self.goal = goal
        self.navigator = self._waypoint_navigator() if goal == "waypoint" else None
        """The `WaypointNavigator` whose waypoints the observations hold (None with ``goal = "goal"``)."""
        if self.navigator is not None:  # only then: the settings of default runs stay as they were
            self.cfg["goal"] = goal
        if self.guards:
            self.cfg["guards"] = list(self.guards)
        self._env_index = np.repeat(np.arange(e), self.agents_per_env)
        self._agent_index = np.tile(np.arange(self.agents_per_env), e)
        self._seed_rng = np.random.default_rng(self.seed)
        self._upcoming: list[int] = []  # seeds drawn from the stream, not yet used
        ahead = getattr(slots, "draws_ahead", False) if slots is not None else len(set(configs)) == 1
        # with the navigator, the worker also makes each robot's first plan of its episode
        prepare = (functools.partial(robot_plans_ahead, margin=self.navigator.planner.margin)
                   if self.navigator is not None else None)
        self._prefetcher = (
            ScenarioPrefetcher(self.sim.pedestrian_controller, map_pool, ahead=4 * SEED_BLOCK, prepare=prepare)
            if prefetch and map_pool and ahead else None
        )
        self._scheduled: dict[int, EnvConfig] = {}  # with slots: the seeds handed to the prefetcher, and their configs
        self.episode_seeds = np.zeros(e, np.int64)
        self._respawns = np.zeros((e, self.agents_per_env), np.int64)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self._acc = {k: np.zeros(e) for k in ("goal", "wall", "pedestrian", "progress", "collision", "collisions",
                                              *FIRST_COLLISION_TERMS)}
        self._started = slots is None or slots.ready
        if self._started:
            self.reset()
        else:  # a curriculum proposes only after its first update: no episode until reset()
            t = torch.zeros(self.num_envs, self.num_obs, dtype=torch.float32, device=device)
            self._obs = TensorDict({"policy": t, "critic": t.clone()}, batch_size=[self.num_envs], device=device)

    # ------------------------------------------------------------------ helpers
    @property
    def num_sim_envs(self) -> int:
        return self.sim.num_envs

    def _learner_mask(self) -> np.ndarray:
        mask = np.zeros((self.sim.num_envs, self.sim.num_agents), bool)
        mask[self._env_index, self._agent_index] = True
        return mask

    def _draw_seeds(self, n: int) -> list[int]:
        """The next n episode seeds. The stream is drawn in blocks of `SEED_BLOCK`, one block ahead when
        prefetching, so the seeds are the same with and without a prefetcher."""
        ahead = SEED_BLOCK if self._prefetcher is not None else 0
        while len(self._upcoming) < n + ahead:
            block = [int(s) for s in self._seed_rng.integers(TRAINING_SEED_BASE, 2**62, size=SEED_BLOCK)]
            self._upcoming.extend(block)
            if self._prefetcher is not None and self.slots is None:
                self._prefetcher.schedule(self.sim.configs[0], block)
        seeds, self._upcoming = self._upcoming[:n], self._upcoming[n:]
        return seeds

    def _schedule_ahead(self) -> None:
        """With slots that know their next configs: hand the prefetcher the (config, seed) pairs of the
        next `SLOTS_AHEAD` episodes that it was not given yet. The k-th upcoming seed goes with the k-th
        upcoming config (a placement redraw shifts them: those pairs are given again)."""
        if self._prefetcher is None or self.slots is None:
            return
        while len(self._upcoming) < SLOTS_AHEAD:
            self._upcoming.extend(int(s) for s in self._seed_rng.integers(TRAINING_SEED_BASE, 2**62, size=SEED_BLOCK))
        configs = self.slots.upcoming(SLOTS_AHEAD)
        seeds = self._upcoming[: len(configs)]
        new = [(c, s) for c, s in zip(configs, seeds) if self._scheduled.get(s) is not c]
        # a chunk at a time (each hand-over to the worker costs milliseconds), sooner if it runs short
        if new and (len(new) >= CHUNK or len(configs) - len(new) < CHUNK):
            self._prefetcher.schedule_pairs(new)
            self._scheduled.update((s, c) for c, s in new)
        window = set(seeds)
        self._scheduled = {s: c for s, c in self._scheduled.items() if s in window}

    def _waypoint_navigator(self) -> Any:
        """The navigator ``wp+SPEC`` wraps a policy of this observation kind in at evaluation
        (`marl_evo.policies.registry.NavigatorPolicy`), with the batch's sensors. Its wrapped controller
        only names the observation kind: the learner acts, through `step`."""

        def learner_acts(obs: np.ndarray) -> np.ndarray:
            raise RuntimeError("CrowdVecEnv's navigator builds observations only; the learner acts")

        return WaypointNavigator(
            PolicyController(learner_acts, self.observation), lidar_beams=self.sim.lidar_beams,
            lidar_range=self.sim.lidar_range, max_neighbours=self.sim.max_neighbours,
            wall_guard="wall" in self.guards, crowd_guard="crowd" in self.guards,
        )

    def _observe(self) -> TensorDict:
        mask = self._learner_mask()
        if self.navigator is not None:
            obs = self.navigator.inner_observation(self.sim.state, mask)
        else:
            obs = self.sim.observe(mask, self.observation)
        t = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)).to(self.device)
        self._obs = TensorDict({"policy": t, "critic": t}, batch_size=[self.num_envs], device=self.device)
        return self._obs

    def _reset_envs(self, envs: np.ndarray) -> None:
        primed: list[tuple[Any, Any]] = []  # (scenario, the robot's first plans made in the worker)

        def drawn(config: EnvConfig, seed: int) -> Any:
            scenario, plans = self._prefetcher.take_prepared(config, seed)
            if plans is not None:
                primed.append((scenario, plans))
            return scenario

        if self.slots is not None:
            seeds, scenarios = self.slots.start(self.sim, envs, self._draw_seeds,
                                                drawn if self._prefetcher is not None else None)
            self._schedule_ahead()
        else:
            seeds = self._draw_seeds(len(envs))
            scenarios = None
            if self._prefetcher is not None:
                scenarios = [drawn(self.sim.configs[e], s) for e, s in zip(envs, seeds)]
        self.sim.reset(seeds, envs, scenarios=scenarios)
        if self.navigator is not None:
            for scenario, plans in primed:
                robot = scenario.agents[0]
                prime(scenario.map.walls, robot.position, robot.goal, plans)
            self.navigator.reset(self.sim.state, envs)
        self.episode_seeds[envs] = seeds
        self._respawns[envs] = 0
        for acc in self._acc.values():
            acc[envs] = 0.0
        rows = np.isin(self._env_index, envs)
        self.episode_length_buf[torch.from_numpy(rows).to(self.device)] = 0

    def _respawn(self, env: int, agent: int) -> None:
        """A new goal for a learning pedestrian that finished while its robot goes on: 8-10 m away like its
        first, its disc ``start_clearance`` from every other agent's goal and position."""
        s = self.sim.state
        self._respawns[env, agent] += 1
        rng = np.random.default_rng([int(self.episode_seeds[env]), agent, int(self._respawns[env, agent])])
        here = s.pos[env, agent]
        others = np.flatnonzero(s.present[env] & (np.arange(s.num_agents) != agent))
        goal_driven = others[self.sim.has_goal[env, others]]
        discs = np.concatenate([s.goal[env, goal_driven], s.pos[env, others]])
        radii = np.concatenate([s.radius[env, goal_driven], s.radius[env, others]])
        goal = new_goal(self.sim.scenarios[env].map, self.sim.configs[env], here, float(s.radius[env, agent]),
                        discs, radii, rng)
        s.goal[env, agent] = goal
        s.finished[env, agent] = False
        self.sim.reached_ever[env, agent] = False
        self.sim.prev_goal_distance[env, agent] = float(np.hypot(*(goal - here)))

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> TensorDict:
        """Start new episodes everywhere (fresh seeds from the stream; configs from the slots object, if any)."""
        self._started = True
        self._reset_envs(np.arange(self.sim.num_envs))
        return self._observe()

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        if not self._started:
            raise RuntimeError("CrowdVecEnv: call reset() after the curriculum's first update, before stepping")
        a = actions.detach().to("cpu", torch.float64).numpy().reshape(self.num_envs, -1)
        if a.shape[1] != self.num_actions:
            raise ValueError(f"actions have shape {tuple(actions.shape)}; expected ({self.num_envs}, {self.num_actions})")
        if not np.isfinite(a).all():
            raise ValueError("actions contain NaN or inf")
        s = self.sim.state
        e_idx, i_idx = self._env_index, self._agent_index
        full = np.zeros((self.sim.num_envs, self.sim.num_agents, 2))
        full[e_idx, i_idx] = decode_actions(a, self.actions, s.v_max[e_idx, i_idx], s.max_turn[e_idx, i_idx])
        if self.guards:  # on the scans and state the last observation was built from
            full = self.navigator.guarded(s, self._learner_mask(), full)
        result = self.sim.step(full)
        score = result.score
        reward = score.reward[e_idx, i_idx]
        terminated = result.terminated[e_idx, i_idx]
        truncated = result.truncated[e_idx, i_idx]

        for name in ("goal", "wall", "pedestrian", "progress", "collision"):
            self._acc[name] += getattr(score, name)[:, ROBOT]
        clean = self._acc["collisions"] == 0  # up to and including the step of the first collision
        for name, term in zip(FIRST_COLLISION_TERMS, ("goal", "wall", "pedestrian")):
            self._acc[name] += np.where(clean, getattr(score, term)[:, ROBOT], 0.0)
        self._acc["collisions"] += result.wall_collision[:, ROBOT] | result.pedestrian_collision[:, ROBOT]
        self.episode_length_buf += 1

        ended = np.flatnonzero(result.done[:, ROBOT])
        log: dict[str, torch.Tensor] = {}
        if len(ended):
            reached = self.sim.reached_ever[ended, ROBOT]
            collided = self._acc["collisions"][ended] > 0
            values = {
                "Episode/success": reached & ~collided,
                "Episode/collision": collided,
                "Episode/timeout": result.truncated[ended, ROBOT],
                "Episode/length": s.step_count[ended],
                "Episode/perfscore": self._acc["goal"][ended] + self._acc["wall"][ended] + self._acc["pedestrian"][ended],
                "Episode/paper_perfscore": sum(self._acc[name][ended] for name in FIRST_COLLISION_TERMS),
                "Episode/term_goal": self._acc["goal"][ended],
                "Episode/term_wall": self._acc["wall"][ended],
                "Episode/term_pedestrian": self._acc["pedestrian"][ended],
                "Episode/term_progress": self._acc["progress"][ended],
                "Episode/term_collision": self._acc["collision"][ended],
            }
            log = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in values.items()}
            if self.slots is not None:
                self.slots.finished(self.sim, ended, {
                    "success": values["Episode/success"], "collisions": self._acc["collisions"][ended],
                    "length": values["Episode/length"],
                    **{term: self._acc[name][ended] for name, term in zip(FIRST_COLLISION_TERMS,
                                                                          ("goal", "wall", "pedestrian"))},
                })
        if self.learn_pedestrians:
            respawn = np.flatnonzero(result.terminated[e_idx, i_idx] & (i_idx != ROBOT) & ~np.isin(e_idx, ended))
            for k in respawn:
                self._respawn(int(e_idx[k]), int(i_idx[k]))
                self.episode_length_buf[int(k)] = 0
        if len(ended):
            self._reset_envs(ended)

        obs = self._observe()
        rewards = torch.from_numpy(reward.astype(np.float32)).to(self.device)
        dones = torch.from_numpy(terminated | truncated).to(self.device)
        time_outs = torch.from_numpy(truncated & ~terminated).to(self.device)
        return obs, rewards, dones, {"time_outs": time_outs, "log": log}

    # ------------------------------------------------------------------ exact resume
    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue exactly: world state, bookkeeping, seeds, the seed stream. Plain
        data only (numpy arrays, numbers, strings, the stream's bit-generator state), so that a checkpoint
        can hold it without pickling (`marl_evo.training.state`)."""
        sim = self.sim
        world = {k: v.copy() for k, v in vars(sim.state).items() if isinstance(v, np.ndarray)}
        book = {k: getattr(sim, k).copy() for k in _SIM_BOOKKEEPING}
        state = {
            "world": world,
            "sim": book,
            "episode_seeds": self.episode_seeds.copy(),
            "respawns": self._respawns.copy(),
            "acc": {k: v.copy() for k, v in self._acc.items()},
            "episode_length_buf": self.episode_length_buf.cpu().numpy().copy(),
            "seed_rng": self._seed_rng.bit_generator.state,
            "upcoming_seeds": np.asarray(self._upcoming, np.int64),
            "cfg": dict(self.cfg),
        }
        if self.slots is not None:
            state.update(self.slots.state_dict(sim))
        if self.navigator is not None:
            state["navigator"] = self.navigator.state_dict()
            state["observation"] = self._obs["policy"].cpu().numpy().copy()
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore `get_state` (of an environment built with the same arguments). A state of another
        layout (missing or unknown keys, arrays of another dtype or number of environments) is refused
        with a ValueError naming the key, before anything changes but the episodes' scenarios."""
        keys = (_STATE_KEYS | (self.slots.state_keys if self.slots is not None else frozenset())
                | (_NAVIGATOR_KEYS if self.navigator is not None else frozenset()))
        optional = getattr(self.slots, "optional_state_keys", frozenset()) if self.slots is not None else frozenset()
        if not isinstance(state, dict) or not keys <= set(state) <= keys | optional:
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"environment state has keys {got}; expected {sorted(keys)}")
        if state["cfg"] != self.cfg:
            raise ValueError(f"saved environment settings {state['cfg']} differ from this environment's {self.cfg}")
        e = self.sim.num_envs
        world_now = {k: v for k, v in vars(self.sim.state).items() if isinstance(v, np.ndarray)}
        world = _checked(state["world"], world_now, e, "world.")
        book = _checked(state["sim"], {k: getattr(self.sim, k) for k in _SIM_BOOKKEEPING}, e, "sim.")
        acc = _checked(state["acc"], self._acc, e, "acc.")
        per_env = _checked({k: state[k] for k in ("episode_seeds", "respawns")},
                           {"episode_seeds": self.episode_seeds, "respawns": self._respawns}, e, "")
        rest = _checked({k: state[k] for k in ("episode_length_buf", "upcoming_seeds")},
                        {"episode_length_buf": self.episode_length_buf.cpu().numpy(),
                         "upcoming_seeds": np.zeros(0, np.int64)}, None, "")
        navigator = observation = None
        if self.navigator is not None:
            navigator = self._waypoint_navigator()
            try:
                navigator.load_state_dict(state["navigator"])
            except ValueError as exc:
                raise ValueError(f"environment state: navigator: {exc}") from None
            observation = _checked({"observation": state["observation"]},
                                   {"observation": np.zeros((0, self.num_obs), np.float32)}, None, "")["observation"]
            if observation.shape != (self.num_envs, self.num_obs):
                raise ValueError(f"environment state: observation has shape {observation.shape}; expected "
                                 f"({self.num_envs}, {self.num_obs})")
        try:
            self._seed_rng.bit_generator.state = state["seed_rng"]
        except (TypeError, ValueError, KeyError) as exc:
            kind = type(self._seed_rng.bit_generator).__name__
            raise ValueError(f"environment state: seed_rng is not a {kind} state: {exc}") from exc
        slots = self.slots.checked_state(state, e) if self.slots is not None else None
        if slots is not None:
            self.slots.load_state(self.sim, slots)
        self.sim.reset(per_env["episode_seeds"].tolist())  # the same scenarios (maps, plans) as when saved
        for k, v in world.items():
            setattr(self.sim.state, k, v)
        for k, v in book.items():
            setattr(self.sim, k, v)
        if self.slots is not None:
            self.sim.fit_agent_columns()
        self._started = True
        self.episode_seeds = per_env["episode_seeds"]
        self._respawns = per_env["respawns"]
        self._acc = acc
        self.episode_length_buf = torch.from_numpy(rest["episode_length_buf"]).to(self.device)
        self._upcoming = [int(x) for x in rest["upcoming_seeds"]]
        if self._prefetcher is not None and self.slots is None and self._upcoming:
            self._prefetcher.schedule(self.sim.configs[0], self._upcoming)
        self._scheduled = {}  # drawn ahead again at the next episode start: after the curriculum's state is back
        if navigator is not None:
            self.navigator = navigator
            t = torch.from_numpy(observation).to(self.device)
            self._obs = TensorDict({"policy": t, "critic": t}, batch_size=[self.num_envs], device=self.device)
        else:
            self._observe()

    @property
    def prefetcher(self) -> ScenarioPrefetcher | None:
        """The scenario prefetcher (None when prefetching is off)."""
        return self._prefetcher

    def close(self) -> None:
        """Stop the scenario prefetcher's worker, if any."""
        if self._prefetcher is not None:
            self._prefetcher.close()
            self._prefetcher = None
