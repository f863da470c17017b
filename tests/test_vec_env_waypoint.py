"""`CrowdVecEnv(goal="waypoint")`: the learner sees the navigator's waypoint as its goal, exactly as a
``wp+`` policy is shown it at evaluation; the default is unchanged."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.controllers.action_codes import decode_actions
from marl_evo.policies.registry import NavigatorPolicy, RobotPolicy
from marl_evo.sensors.observation import observe
from marl_evo.simulation import CrowdSimulation
from marl_evo.training.slots import CurriculumSlots
from marl_evo.vec_env import GOAL_KINDS, CrowdVecEnv

ROOMS = paper_ranges().base.replace(
    room_number=2, pedestrian_number=3, lidar_beams=36, max_neighbours=3, time_limit=6.0,
)


class _Replay(RobotPolicy):
    """A policy that records the observations it is shown and plays given normalised actions."""

    def __init__(self, observation: str, actions: list[np.ndarray], v_pref: np.ndarray, max_turn: np.ndarray) -> None:
        self.spec = "replay"
        self.observation = observation
        self.actions, self.v_pref, self.max_turn = actions, v_pref, max_turn
        self.seen: list[np.ndarray] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a = self.actions[len(self.seen)]
        self.seen.append(np.array(obs))
        return decode_actions(a, "continuous", self.v_pref, self.max_turn)


def _shown_by_wp_plus(config: EnvConfig, seed: int, map_pool: int, actions: list[np.ndarray],
                      observation: str = "full") -> tuple[list[np.ndarray], list[np.ndarray]]:
    """What ``wp+`` shows a policy over one episode (config, seed) driven by ``actions`` [1, 2] per step,
    built as evaluation builds it; and the navigator's waypoints."""
    sim = CrowdSimulation(config, 1, map_pool=map_pool)
    sim.reset([seed])
    policy = _Replay(observation, actions, sim.state.v_max[:, 0].copy(), sim.state.max_turn[:, 0].copy())
    wp = NavigatorPolicy("wp+replay", policy, config)
    ctrl = wp.as_controller()
    sim = CrowdSimulation(config, 1, controllers={wp.controller_key: ctrl}, robot_controller=wp.controller_key,
                          map_pool=map_pool)
    sim.reset([seed])
    waypoints = []
    for _ in actions:
        result = sim.step()
        waypoints.append(ctrl.waypoints[0, 0].copy())
        if result.done[0, 0]:
            break
    return policy.seen, waypoints


def test_goal_option_is_checked():
    with pytest.raises(ValueError, match=r"goal = 'plan'.*\('goal', 'waypoint'\)"):
        CrowdVecEnv(ROOMS, 1, goal="plan")
    assert GOAL_KINDS == ("goal", "waypoint")


def test_default_goal_is_the_goal_and_settings_unchanged():
    """goal = "goal" (the default) observes the simulation as before, and keeps the saved settings as
    they were (so runs saved before the option resume)."""
    a = CrowdVecEnv(ROOMS, 2, seed=3, map_pool=2)
    b = CrowdVecEnv(ROOMS, 2, seed=3, map_pool=2, goal="goal")
    assert a.navigator is None and "goal" not in a.cfg and a.cfg == b.cfg
    gen = torch.Generator().manual_seed(0)
    for _ in range(12):
        mask = np.zeros((2, a.sim.num_agents), bool)
        mask[:, 0] = True
        expected = observe(a.sim.state, mask, "full", 36, ROOMS.lidar_range, 3).astype(np.float32)
        assert np.array_equal(a.get_observations()["policy"].numpy(), expected)
        assert torch.equal(a.get_observations()["policy"], b.get_observations()["policy"])
        act = torch.rand(2, 2, generator=gen) * 2 - 1
        (_, ra, da, _), (_, rb, db, _) = a.step(act), b.step(act)
        assert torch.equal(ra, rb) and torch.equal(da, db)


@pytest.mark.parametrize("observation", ["full", "ga3c"])
def test_waypoint_observation_is_what_wp_plus_shows(observation):
    """For the same seeds and actions, the training env's observations (goal slots included) are exactly
    those the wp+ wrapper hands its policy at evaluation, and its waypoints are the navigator's."""
    env = CrowdVecEnv(ROOMS, 2, seed=4, map_pool=2, observation=observation, goal="waypoint")
    plain = CrowdVecEnv(ROOMS, 2, seed=4, map_pool=2, observation=observation)
    assert env.cfg["goal"] == "waypoint" and np.array_equal(env.episode_seeds, plain.episode_seeds)
    gen = torch.Generator().manual_seed(1)
    steps = 10
    normalised = [torch.rand(2, 2, generator=gen) * 1.6 - 0.8 for _ in range(steps)]
    seen, waypoints = [env.get_observations()["policy"].numpy().copy()], []
    differs = False
    for a in normalised[:-1]:
        waypoints.append(env.navigator.waypoints[:, 0].copy())
        obs, r, d, _ = env.step(a)
        _, r0, d0, _ = plain.step(a)
        assert torch.equal(r, r0) and torch.equal(d, d0)  # rewards and ends are those of the real goal
        assert not d.any(), "an episode ended inside the compared steps"
        seen.append(obs["policy"].numpy().copy())
        differs |= not torch.equal(obs["policy"], plain.get_observations()["policy"])
    assert differs  # in rooms the waypoint is not the goal
    for k in range(2):
        shown, wps = _shown_by_wp_plus(ROOMS, int(env.episode_seeds[k]), 2,
                                       [x[k : k + 1].double().numpy() for x in normalised], observation)
        for t in range(steps - 1):
            assert np.array_equal(seen[t][k], shown[t][0].astype(np.float32)), f"slot {k}, step {t}"
            assert np.array_equal(waypoints[t][k], wps[t])


def _uniform(time_limit: float, seed: int = 2):
    from marl_evo.curriculum import load_curriculum, make_curriculum

    parsed = load_curriculum(f"{__file__.rsplit('/tests/', 1)[0]}/curricula/uniform.toml")
    base = paper_ranges().base.replace(lidar_beams=36, max_neighbours=3, time_limit=time_limit)
    parsed = dataclasses.replace(parsed, ranges=dataclasses.replace(parsed.ranges, base=base))
    cur = make_curriculum(parsed, seed)
    cur.update(0, None)
    return cur, base


def test_curriculum_episodes_plan_on_their_own_maps():
    """With a curriculum the slots' configs (maps) change per episode; every new episode's waypoints are
    those wp+ shows on that episode's config and seed."""
    cur, base = _uniform(1.0)
    env = CrowdVecEnv(base, 2, seed=6, map_pool=2, slots=CurriculumSlots(cur), goal="waypoint")
    gen = torch.Generator().manual_seed(2)
    episodes: dict[tuple[int, int], dict] = {}  # (slot, seed) -> config, observations, actions

    def note_start(k: int) -> None:
        ep = {"config": env.sim.configs[k], "obs": [], "actions": []}
        episodes[(k, int(env.episode_seeds[k]))] = ep

    for k in range(2):
        note_start(k)
    for _ in range(3 * base.max_steps):
        for k in range(2):
            episodes[(k, int(env.episode_seeds[k]))]["obs"].append(env.get_observations()["policy"][k].numpy().copy())
        a = torch.rand(2, 2, generator=gen) * 2 - 1
        for k in range(2):
            episodes[(k, int(env.episode_seeds[k]))]["actions"].append(a[k : k + 1].double().numpy())
        _, _, dones, _ = env.step(a)
        for k in np.flatnonzero(dones.numpy()):
            note_start(int(k))
    later = [(key, ep) for key, ep in episodes.items() if len(ep["obs"]) >= 3 and key not in list(episodes)[:2]]
    assert len({ep["config"] for _, ep in episodes.items()}) > 2 and len(later) >= 2
    for (k, seed), ep in later[:3]:
        shown, _ = _shown_by_wp_plus(ep["config"], seed, 2, ep["actions"])
        n = min(len(shown), len(ep["obs"]))
        for t in range(n):
            assert np.array_equal(ep["obs"][t], shown[t][0].astype(np.float32)), f"slot {k}, seed {seed}, step {t}"


@pytest.mark.parametrize("curriculum", [False, True])
def test_waypoint_env_resumes_exactly(curriculum):
    """get_state (through the plain checkpoint form) restored into a fresh environment continues exactly:
    the navigator's plans and standing tracker are part of the state."""
    from marl_evo.training.state import from_plain, to_plain

    def make():
        if curriculum:
            cur, base = _uniform(2.0, seed=4)
            return CrowdVecEnv(base, 3, seed=8, map_pool=2, slots=CurriculumSlots(cur), goal="waypoint"), cur
        return CrowdVecEnv(ROOMS.replace(time_limit=3.0), 3, seed=8, map_pool=2, goal="waypoint"), None

    env, cur = make()
    gen = torch.Generator().manual_seed(3)
    actions = [torch.rand(3, 2, generator=gen) * 2 - 1 for _ in range(40)]
    for a in actions[:17]:
        env.step(a)
    saved = to_plain(env.get_state())
    saved_cur = to_plain(cur.state_dict()) if cur is not None else None
    assert env.navigator.planner.plans  # something to restore
    first = [env.step(a) for a in actions[17:]]
    env2, cur2 = make()
    env2.set_state(from_plain(saved))
    if cur2 is not None:
        cur2.load_state_dict(from_plain(saved_cur))
    second = [env2.step(a) for a in actions[17:]]
    ends = 0
    for (o1, r1, d1, _), (o2, r2, d2, _) in zip(first, second):
        assert torch.equal(o1["policy"], o2["policy"]) and torch.equal(r1, r2) and torch.equal(d1, d2)
        ends += int(d1.sum())
    assert ends > 0


def test_waypoint_state_layout_is_checked():
    env = CrowdVecEnv(ROOMS, 1, seed=0, map_pool=1, goal="waypoint")
    state = env.get_state()
    plain = CrowdVecEnv(ROOMS, 1, seed=0, map_pool=1)
    with pytest.raises(ValueError, match="settings"):
        plain.set_state({k: v for k, v in state.items() if k not in ("navigator", "observation")})
    bad = dict(state, navigator={**state["navigator"], "planner": {"agents": np.zeros((1, 2), np.int64)}})
    with pytest.raises(ValueError, match="navigator: planner state has keys"):
        env.set_state(bad)
    with pytest.raises(ValueError, match="observation has shape"):
        env.set_state(dict(state, observation=np.zeros((2, env.num_obs), np.float32)))


def test_guards_need_the_waypoint_goal_and_known_names():
    with pytest.raises(ValueError, match="need goal = 'waypoint'"):
        CrowdVecEnv(ROOMS, 1, seed=0, map_pool=1, guards=("wall",))
    with pytest.raises(ValueError, match="distinct names"):
        CrowdVecEnv(ROOMS, 1, seed=0, map_pool=1, goal="waypoint", guards=("walls",))
    env = CrowdVecEnv(ROOMS, 1, seed=0, map_pool=1, goal="waypoint", guards=("crowd", "wall"))
    assert env.guards == ("wall", "crowd") and env.navigator.wall_guard and env.navigator.crowd_guard


def test_guarded_training_steps_touch_no_wall_and_resume_exactly():
    """With the wall and crowd guards the learner's random actions never bring the robot into a wall, and
    the guards' memory is part of the state: a restored environment continues exactly."""
    from marl_evo.training.state import from_plain, to_plain

    def make():
        return CrowdVecEnv(ROOMS.replace(time_limit=3.0), 3, seed=8, map_pool=2, goal="waypoint",
                           guards=("wall", "crowd"))

    env = make()
    gen = torch.Generator().manual_seed(5)
    actions = [torch.rand(3, 2, generator=gen) * 2 - 1 for _ in range(40)]
    for a in actions[:17]:
        env.step(a)
        assert not env.sim.state.wall_contact[:, 0].any()
    saved = to_plain(env.get_state())
    assert saved["navigator"]["crowd"]  # the guard's memory travels with the state
    first = [env.step(a) for a in actions[17:]]
    env2 = make()
    env2.set_state(from_plain(saved))
    second = [env2.step(a) for a in actions[17:]]
    for (o1, r1, d1, _), (o2, r2, d2, _) in zip(first, second):
        assert torch.equal(o1["policy"], o2["policy"]) and torch.equal(r1, r2) and torch.equal(d1, d2)
