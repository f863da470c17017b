"""`CrowdVecEnv` against rsl-rl's VecEnv contract: shapes, dtypes, time-outs, auto-reset, seeding, resume."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from marl_evo.config import EnvConfig
from marl_evo.vec_env import LOG_KEYS, TRAINING_SEED_BASE, CrowdVecEnv

TINY = EnvConfig(
    map_family="empty", arena_size=8.0, pedestrian_number=2, pedestrian_policy=0.0, lidar_beams=36,
    max_neighbours=3, goal_distance_min=3.0, goal_distance_max=5.0, time_limit=2.0,
)
FULL = 36 + 5 + 7 * 3


def _random_actions(env: CrowdVecEnv, gen: torch.Generator) -> torch.Tensor:
    if env.actions == "discrete":
        return torch.randint(0, 11, (env.num_envs, 1), generator=gen).float()
    return torch.rand(env.num_envs, 2, generator=gen) * 2 - 1


@pytest.mark.parametrize(
    "kwargs, per_env, dim, n_act",
    [
        ({}, 1, FULL, 2),
        ({"observation": "full+memory"}, 1, FULL + 8 * 3, 2),
        ({"observation": "ga3c", "actions": "discrete"}, 1, 138, 1),
        ({"learn_pedestrians": True, "actions": "discrete"}, 3, FULL, 1),
    ],
)
def test_contract(kwargs, per_env, dim, n_act):
    env = CrowdVecEnv(TINY, 3, seed=1, map_pool=1, **kwargs)
    assert isinstance(env, VecEnv)
    assert env.num_envs == 3 * per_env and env.num_actions == n_act
    assert env.max_episode_length == TINY.max_steps and env.device == "cpu"
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and set(obs.keys()) == {"policy", "critic"}
    assert obs.batch_size == torch.Size([env.num_envs])
    assert obs["policy"].shape == (env.num_envs, dim) and obs["policy"].dtype == torch.float32
    gen = torch.Generator().manual_seed(0)
    seen_done = False
    for _ in range(2 * TINY.max_steps + 2):
        previous = obs
        obs, rewards, dones, extras = env.step(_random_actions(env, gen))
        assert obs is not previous  # a new TensorDict every step
        assert rewards.shape == (env.num_envs,) and rewards.dtype == torch.float32
        assert dones.shape == (env.num_envs,) and dones.dtype == torch.bool
        assert extras["time_outs"].shape == (env.num_envs,) and extras["time_outs"].dtype == torch.bool
        assert not (extras["time_outs"] & ~dones).any()
        assert torch.isfinite(rewards).all() and torch.isfinite(obs["policy"]).all()
        assert env.episode_length_buf.shape == (env.num_envs,)
        if dones.any():
            seen_done = True
        if extras["log"]:
            assert set(extras["log"]) == set(LOG_KEYS)
            assert all(v.ndim == 1 and torch.isfinite(v).all() for v in extras["log"].values())
    assert seen_done


def test_time_limit_truncates_and_resets_with_fresh_seeds():
    env = CrowdVecEnv(TINY.replace(pedestrian_number=0), 2, seed=4, map_pool=1)
    first = env.episode_seeds.copy()
    assert (first >= TRAINING_SEED_BASE).all()
    stand = torch.tensor([[-1.0, 0.0]]).repeat(2, 1)  # speed 0: no goal, no collision
    for step in range(1, TINY.max_steps + 1):
        _obs, _rewards, dones, extras = env.step(stand)
        if step < TINY.max_steps:
            assert not dones.any()
            assert torch.equal(env.episode_length_buf, torch.full((2,), step))
    assert dones.all() and extras["time_outs"].all()
    assert torch.equal(extras["log"]["Episode/timeout"], torch.ones(2))
    assert torch.equal(extras["log"]["Episode/length"], torch.full((2,), float(TINY.max_steps)))
    assert (env.episode_seeds != first).all()
    assert (env.episode_length_buf == 0).all() and (env.sim.state.step_count == 0).all()


def test_learning_pedestrians_share_the_batch_and_get_new_goals():
    env = CrowdVecEnv(TINY.replace(time_limit=6.0), 2, seed=2, map_pool=1, learn_pedestrians=True, actions="discrete")
    assert env.num_envs == 6
    assert list(env._env_index) == [0, 0, 0, 1, 1, 1] and list(env._agent_index) == [0, 1, 2, 0, 1, 2]
    assert env.sim.external[:, :3].all()
    # drive every pedestrian straight to its goal through the discrete "full speed ahead" action
    from marl_evo.controllers import StraightToGoal

    straight = StraightToGoal()
    respawned = False
    for _ in range(30):
        s = env.sim.state
        cmd = straight.act(s, s.present, None)
        # nearest GA3C action for each agent's wanted turn at full speed
        turn = cmd[env._env_index, env._agent_index, 1]
        idx = np.array([0, 1, 2, 3, 4])[np.abs(np.array([-2, -1, 0, 1, 2]) * np.pi / 12 - turn[:, None]).argmin(1)]
        goals = s.goal.copy()
        _obs, _rewards, dones, _extras = env.step(torch.from_numpy(idx[:, None].astype(np.float32)))
        peds = env._agent_index != 0
        moved_goal = (np.hypot(*(env.sim.state.goal - goals).transpose(2, 0, 1))[env._env_index, env._agent_index] > 0)
        if (moved_goal & peds & ~np.isin(env._env_index, np.flatnonzero(dones.numpy()[::3]))).any():
            respawned = True
    assert respawned
    assert not env.sim.state.finished[:, 1:3].all()  # pedestrians keep walking


def test_seeded_streams_are_reproducible():
    def run(seed):
        env = CrowdVecEnv(TINY, 2, seed=seed, map_pool=1)
        gen = torch.Generator().manual_seed(9)
        out = []
        for _ in range(25):
            obs, r, d, _ = env.step(_random_actions(env, gen))
            out.append(torch.cat([obs["policy"].flatten(), r, d.float()]))
        return torch.stack(out)

    a, b, c = run(5), run(5), run(6)
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize("observation", ["full", "full+memory"])
def test_get_state_set_state_continues_exactly(observation):
    env = CrowdVecEnv(TINY, 2, seed=7, map_pool=1, observation=observation)
    gen = torch.Generator().manual_seed(1)
    for _ in range(7):
        env.step(_random_actions(env, gen))
    state = env.get_state()
    rng_state = gen.get_state()
    expected = [env.step(_random_actions(env, gen)) for _ in range(15)]
    other = CrowdVecEnv(TINY, 2, seed=7, map_pool=1, observation=observation)
    other.set_state(state)
    gen.set_state(rng_state)
    for obs, r, d, _ in expected:
        obs2, r2, d2, _ = other.step(_random_actions(other, gen))
        assert torch.equal(obs["policy"], obs2["policy"]) and torch.equal(r, r2) and torch.equal(d, d2)
    with pytest.raises(ValueError, match="differ"):
        CrowdVecEnv(TINY, 2, seed=8, map_pool=1).set_state(state)


def test_state_through_a_weights_only_checkpoint_continues_exactly(tmp_path):
    """With learning pedestrians (respawn counters) and the state saved and read as a checkpoint is."""
    from marl_evo.training.state import from_plain, to_plain

    env = CrowdVecEnv(TINY, 2, seed=3, map_pool=1, learn_pedestrians=True)
    gen = torch.Generator().manual_seed(2)
    for _ in range(12):
        env.step(_random_actions(env, gen))
    torch.save(to_plain(env.get_state()), tmp_path / "state.pt")
    rng_state = gen.get_state()
    expected = [env.step(_random_actions(env, gen)) for _ in range(15)]
    other = CrowdVecEnv(TINY, 2, seed=3, map_pool=1, learn_pedestrians=True)
    other.set_state(from_plain(torch.load(tmp_path / "state.pt", weights_only=True)))
    gen.set_state(rng_state)
    for obs, r, d, _ in expected:
        obs2, r2, d2, _ = other.step(_random_actions(other, gen))
        assert torch.equal(obs["policy"], obs2["policy"]) and torch.equal(r, r2) and torch.equal(d, d2)


@pytest.mark.parametrize(
    "change, pattern",
    [
        (lambda s: s.pop("acc"), r"environment state has keys .*; expected \['acc', "),
        (lambda s: s.update(extra=1), r"environment state has keys .*'extra'"),
        (lambda s: s["world"].update(__class__=np.zeros(2)), r"environment state: world\.has keys .*'__class__'"),
        (lambda s: s["world"].update(pos=s["world"]["pos"].astype(np.float32)),
         r"world\.pos is a float32 array of shape \(2, 3, 2\); expected a float64 array of 3 dimension\(s\), 2 row"),
        (lambda s: s["sim"].update(has_goal=s["sim"]["has_goal"][:1]), r"sim\.has_goal is a bool array of shape \(1, 3\)"),
        (lambda s: s.update(upcoming_seeds=[1, 2]), r"upcoming_seeds is a list; expected a int64 array"),
        (lambda s: s.update(seed_rng={"bit_generator": "MT19937"}), r"seed_rng is not a PCG64 state"),
    ],
)
def test_set_state_refuses_another_layout(change, pattern):
    env = CrowdVecEnv(TINY, 2, seed=7, map_pool=1)
    gen = torch.Generator().manual_seed(1)
    for _ in range(3):
        env.step(_random_actions(env, gen))
    before = env.get_state()
    state = env.get_state()
    change(state)
    with pytest.raises(ValueError, match=pattern):
        env.set_state(state)
    after = env.get_state()  # a refused state changes nothing
    assert all(np.array_equal(before["world"][k], after["world"][k]) for k in before["world"])
    assert before["seed_rng"] == after["seed_rng"] and np.array_equal(before["upcoming_seeds"], after["upcoming_seeds"])


def test_bad_arguments():
    with pytest.raises(ValueError, match="observation"):
        CrowdVecEnv(TINY, 1, observation="camera")
    with pytest.raises(ValueError, match="actions"):
        CrowdVecEnv(TINY, 1, actions="joystick")
    with pytest.raises(ValueError, match="seed"):
        CrowdVecEnv(TINY, 1, seed=-1)
    with pytest.raises(ValueError, match="same pedestrian_number"):
        CrowdVecEnv([TINY, TINY.replace(pedestrian_number=3)], learn_pedestrians=True)
    env = CrowdVecEnv(TINY, 1, map_pool=1)
    with pytest.raises(ValueError, match="NaN"):
        env.step(torch.tensor([[float("nan"), 0.0]]))
    with pytest.raises(ValueError, match="expected \\(1, 2\\)"):
        env.step(torch.zeros(1, 3))
