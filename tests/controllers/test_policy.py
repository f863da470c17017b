"""Any callable policy drives agents from their own observations."""

import numpy as np
import pytest

from marl_evo import CrowdSimulation, EnvConfig
from marl_evo.controllers import PolicyController
from marl_evo.sensors.observation import FullLayout


def _goal_seeker(layout: FullLayout):
    def policy(obs: np.ndarray) -> np.ndarray:
        goal = obs[:, layout.goal]  # the goal in the agent's own frame
        turn = np.arctan2(goal[:, 1], goal[:, 0])
        speed = np.minimum(np.hypot(goal[:, 0], goal[:, 1]) / 0.2, 1.0)
        return np.stack([speed * (np.abs(turn) < 0.6), turn], axis=1)

    return policy


def test_policy_driven_pedestrians_reach_their_own_goals():
    cfg = EnvConfig(room_number=0, pedestrian_number=4, pedestrian_speed=1.0, lidar_beams=16, end_on_collision=False)
    layout = FullLayout(cfg.lidar_beams, cfg.max_neighbours)
    seen = []

    def recording(obs):
        seen.append(obs.shape)
        return _goal_seeker(layout)(obs)

    sim = CrowdSimulation(cfg, 2, controllers={"policy": PolicyController(recording, "full")},
                          robot_controller="static", pedestrian_controller="policy")
    sim.reset([0, 1])
    reached = np.zeros((2, sim.num_agents), bool)
    for _ in range(cfg.max_steps):
        r = sim.step()
        reached |= r.reached
    # the robot stands still, so the episode runs to its time limit while the pedestrians walk
    assert reached[:, 1 : 1 + cfg.pedestrian_number].all()
    assert seen[0] == (2 * cfg.pedestrian_number, layout.size)


def test_ga3c_observation_kind_is_passed():
    shapes = []

    def policy(obs):
        shapes.append(obs.shape)
        return np.zeros((len(obs), 2))

    sim = CrowdSimulation(EnvConfig(pedestrian_number=3, lidar_beams=8), controllers={"policy": PolicyController(policy, "ga3c")},
                          robot_controller="policy")
    sim.reset([0])
    sim.step()
    assert shapes == [(1, 138)]


def test_bad_policy_output():
    sim = CrowdSimulation(EnvConfig(pedestrian_number=1, lidar_beams=8),
                          controllers={"policy": PolicyController(lambda o: np.zeros((len(o), 3)))},
                          robot_controller="policy")
    sim.reset([0])
    with pytest.raises(ValueError, match=r"policy returned actions of shape \(1, 3\); expected \(1, 2\)"):
        sim.step()
    with pytest.raises(ValueError, match="needs a callable"):
        PolicyController(3)
