"""The policy registry: specs, the policies they give, and clear errors for bad specs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from marl_evo.config import EnvConfig
from marl_evo.controllers import StraightToGoal
from marl_evo.controllers.policy import PolicyController
from marl_evo.policies import load
from marl_evo.policies.ga3c_cadrl import GA3C_ACTIONS, GA3CCADRL
from marl_evo.policies.registry import POLICY_FORMAT, GA3CPolicy, ScriptedPolicy, TorchPolicy, build_actor
from marl_evo.simulation import CrowdSimulation

TINY = EnvConfig(
    map_family="empty", arena_size=8.0, pedestrian_number=2, pedestrian_policy=0.0, lidar_beams=36,
    max_neighbours=3, goal_distance_min=3.0, goal_distance_max=5.0, time_limit=4.0,
)


def _policy_file(path, config=TINY, seed=0):
    """A policy file as training writes it, with a small untrained LidarModel actor."""
    from marl_evo.sensors.observation import observation_size

    meta = {
        "format": POLICY_FORMAT, "version": 1, "observation": "full", "actions": "continuous",
        "obs_dim": observation_size("full", config.lidar_beams, config.max_neighbours), "num_actions": 2,
        "lidar_beams": config.lidar_beams, "lidar_range": config.lidar_range,
        "max_neighbours": config.max_neighbours, "max_turn": config.robot_max_turn, "group": "policy",
        "actor": {
            "class_name": "marl_evo.policies.rsl_models:LidarModel", "hidden_dims": [16], "lidar_beams": 36,
            "lidar_bins": 12, "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.5},
        },
    }
    torch.manual_seed(seed)
    actor = build_actor(meta)
    torch.save({"policy": meta, "actor_state_dict": actor.state_dict()}, path)
    return path


def test_scripted_spec():
    policy = load("straight")
    assert isinstance(policy, ScriptedPolicy) and policy.observation is None
    assert isinstance(policy.as_controller(), StraightToGoal)
    with pytest.raises(TypeError, match="world state"):
        policy(np.zeros((1, 4)))
    assert load(" static ").name == "static"


def test_ga3c_spec_is_greedy_and_scaled_by_preferred_speed(ga3c_prefix):
    policy = load(f"ga3c-cadrl:{ga3c_prefix}")
    assert isinstance(policy, GA3CPolicy) and policy.observation == "ga3c"
    sim = CrowdSimulation(TINY.replace(robot_speed=0.8), 3, map_pool=1)
    sim.reset([0, 1, 2])
    mask = sim.state.present.copy()
    obs = sim.observe(mask, "ga3c")
    actions = policy(obs)
    assert actions.shape == (len(obs), 2)
    index = GA3CCADRL.from_tf_checkpoint(ga3c_prefix).act(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(actions[:, 1], GA3C_ACTIONS[index, 1])
    np.testing.assert_allclose(actions[:, 0], GA3C_ACTIONS[index, 0] * obs[:, 3])
    assert isinstance(policy.as_controller(), PolicyController)


def test_ga3c_drives_any_agent(ga3c_prefix):
    policy = load(f"ga3c-cadrl:{ga3c_prefix}")
    key = policy.controller_key
    sim = CrowdSimulation(TINY, 2, controllers={key: policy.as_controller()}, robot_controller=key,
                          pedestrian_controller=key, map_pool=1)
    sim.reset([3, 4])
    before = sim.state.pos.copy()
    sim.step()
    moved = np.hypot(*(sim.state.pos - before).transpose(2, 0, 1))[sim.state.present]
    assert (moved > 0).any() and np.isfinite(moved).all()


@pytest.mark.parametrize(
    "spec, pattern",
    [
        ("nope", r"unknown policy spec 'nope'.*straight.*ga3c-cadrl:PATH_PREFIX"),
        ("", r"expected a scripted controller name"),
        ("ga3c-cadrl:", r"needs a checkpoint prefix"),
        ("ga3c-cadrl:/no/such/network_01900000", r"checkpoint file\(s\) not found"),
        ("/no/such/run", r"'/no/such/run': no such file or folder"),
        ("missing.pt", r"'missing.pt': no such file or folder"),
        ("policy", r"needs a callable"),
    ],
)
def test_bad_specs(spec, pattern):
    with pytest.raises(ValueError, match=pattern):
        load(spec)


def test_corrupt_checkpoints(tmp_path):
    prefix = tmp_path / "network_01900000"
    (tmp_path / "network_01900000.index").write_bytes(b"not a leveldb table")
    (tmp_path / "network_01900000.data-00000-of-00001").write_bytes(b"\0" * 64)
    with pytest.raises(ValueError, match="not a readable GA3C-CADRL checkpoint"):
        load(f"ga3c-cadrl:{prefix}")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"garbage, not a torch file")
    with pytest.raises(ValueError, match="garbage.pt.*not a marl-evo checkpoint"):
        load(str(garbage))
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ValueError, match="not a marl-evo policy"):
        load(str(other))
    empty_run = tmp_path / "run"
    empty_run.mkdir()
    with pytest.raises(ValueError, match="no policy.pt and no model_"):
        load(str(empty_run))


def test_torch_policy_file_and_run_folder(tmp_path):
    path = _policy_file(tmp_path / "policy.pt")
    policy = load(str(path), TINY)
    assert isinstance(policy, TorchPolicy) and policy.observation == "full"
    sim = CrowdSimulation(TINY, 2, map_pool=1)
    sim.reset([0, 1])
    mask = np.zeros(sim.state.present.shape, bool)
    mask[:, 0] = True
    actions = policy(sim.observe(mask, "full"))
    assert actions.shape == (2, 2)
    assert (actions[:, 0] >= 0).all() and (actions[:, 0] <= TINY.robot_speed).all()
    assert (np.abs(actions[:, 1]) <= TINY.robot_max_turn + 1e-12).all()
    # a run folder stands for its policy.pt
    assert isinstance(load(str(tmp_path)), TorchPolicy)
    # it drives a simulation as a controller, the robot or the pedestrians
    key = policy.controller_key
    sim = CrowdSimulation(TINY, 2, controllers={key: policy.as_controller()}, robot_controller=key,
                          pedestrian_controller=key, map_pool=1)
    sim.reset([5, 6])
    sim.step()
    with pytest.raises(ValueError, match="expects observations"):
        policy(np.zeros((2, 7), np.float32))


def test_run_folder_picks_newest_checkpoint(tmp_path):
    meta_file = _policy_file(tmp_path / "x.pt")
    data = torch.load(meta_file, weights_only=True)
    for it, seed in ((3, 1), (10, 2)):
        torch.manual_seed(seed)
        actor = build_actor(data["policy"])
        torch.save({"actor_state_dict": actor.state_dict(), "infos": {"policy": data["policy"]}, "iter": it},
                   tmp_path / f"model_{it}.pt")
    (tmp_path / "x.pt").unlink()
    policy = load(str(tmp_path))
    newest = torch.load(tmp_path / "model_10.pt", weights_only=True)["actor_state_dict"]
    assert all(torch.equal(policy.actor.state_dict()[k], v) for k, v in newest.items())


def test_config_mismatch_is_reported_before_work(tmp_path):
    path = _policy_file(tmp_path / "policy.pt")
    with pytest.raises(ValueError, match="lidar_beams = 36.*config has 360"):
        load(str(path), TINY.replace(lidar_beams=360))


def test_shipped_policies_are_driven_as_they_were_trained():
    """A waypoint-trained shipped policy is listed inside the navigator (wp+), the others as files."""
    from marl_evo.commands.common import shipped_policies
    from marl_evo.policies.registry import as_trained

    root = Path(__file__).resolve().parents[2] / "policies"
    specs = shipped_policies(root)
    assert f"wp+{root / 'ppo_rooms.pt'}" in specs
    assert str(root / "ppo_open_arena.pt") in specs
    assert as_trained(root / "ppo_open_arena.pt") == str(root / "ppo_open_arena.pt")
