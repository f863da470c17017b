"""Estimated sensing: position noise, the constant-velocity Kalman filter, the controller wrapper."""

from __future__ import annotations

import numpy as np
import pytest

from marl_evo import EnvConfig
from marl_evo.controllers.base import Controller
from marl_evo.evaluation.rollout import run_episodes
from marl_evo.policies.registry import SensedPolicy, load
from marl_evo.sensors.estimation import ConstantVelocityKalman, EstimatedSensing, position_noise
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.state import WorldState

OPEN = EnvConfig(map_family="open", room_number=0, pedestrian_number=3, pedestrian_policy=0.0)


def test_noise_is_gaussian_and_counter_based():
    state = WorldState.zeros(400, 50, 0)
    state.key[:] = np.arange(400, dtype=np.uint64) * 7 + 1
    a = position_noise(state, 0.1)
    assert abs(a.std() - 0.1) < 0.002 and abs(a.mean()) < 0.002
    np.testing.assert_array_equal(a[3:5], position_noise(_rows(state, [3, 4]), 0.1))  # batched = alone
    state.step_count[:] = 1
    assert not np.allclose(a, position_noise(state, 0.1))


def _rows(state: WorldState, rows: list[int]) -> WorldState:
    small = WorldState.zeros(len(rows), state.num_agents, 0)
    small.key[:], small.step_count[:] = state.key[rows], state.step_count[rows]
    return small


def test_kalman_recovers_a_constant_velocity_from_noisy_positions():
    rng = np.random.default_rng(0)
    kf = ConstantVelocityKalman(0.1)
    true_vel = np.array([0.8, -0.5])
    dt = np.full(64, 0.2)
    last = None
    for k in range(40):
        z = (true_vel * 0.2 * k)[None, None, :] + rng.normal(0.0, 0.1, (64, 1, 2))
        pos, vel = kf.update(z, dt)
        difference, last = (None if last is None else (z - last) / 0.2), z
    error = np.hypot(*(vel[:, 0] - true_vel).T)
    naive = np.hypot(*(difference[:, 0] - true_vel).T)
    assert np.median(error) < 0.4 and np.median(error) < np.median(naive) / 2.5
    kf.reset(np.array([0]))
    _, vel = kf.update(np.zeros((64, 1, 2)), dt)
    np.testing.assert_array_equal(vel[0], 0.0)  # a new track starts at rest


def test_default_config_wraps_nothing_and_sensing_configs_do():
    policy = load("mpc", OPEN)
    assert not isinstance(policy, SensedPolicy)
    sensed = load("mpc", OPEN.replace(sensing_noise=0.1, velocity_estimate="kalman"))
    assert isinstance(sensed, SensedPolicy) and sensed.spec == "mpc"
    assert isinstance(sensed.as_controller(), EstimatedSensing)
    assert sensed.controller_key != policy.controller_key
    with pytest.raises(ValueError, match="velocity_estimate"):
        OPEN.replace(velocity_estimate="guess")
    with pytest.raises(ValueError, match="sensing_noise"):
        OPEN.replace(sensing_noise=-1.0)


class Spy(Controller):
    observation = "full"

    def __init__(self) -> None:
        self.states: list[WorldState] = []

    def act(self, state, mask, obs):
        self.states.append(state)
        return np.zeros(state.pos.shape)


def test_wrapper_hides_true_positions_of_others_but_not_its_own():
    spy = Spy()
    sensing = EstimatedSensing(spy, 0.1, "kalman", lidar_beams=OPEN.lidar_beams, max_neighbours=OPEN.max_neighbours)
    sim = CrowdSimulation(OPEN, 2)
    sim.reset([0, 1])
    state = sim.state
    mask = np.zeros(state.present.shape, bool)
    mask[:, 0] = True
    sensing.act(state, mask, None)
    seen = spy.states[-1]
    np.testing.assert_array_equal(seen.pos[mask], state.pos[mask])  # its own odometry
    others = state.present & ~mask
    gap = np.hypot(*(seen.pos[others] - state.pos[others]).T)
    assert (gap > 0.0).all() and (gap < 0.6).all()
    est, _ = sensing.estimates(state)  # the same step: the same estimates, no second measurement
    assert est is sensing._estimate[0]


def test_sensed_episodes_run_and_exact_sensing_equals_the_default():
    plain = run_episodes(OPEN, "mpc", 3, 0, num_envs=3)
    exact = run_episodes(OPEN.replace(velocity_estimate="exact", sensing_noise=0.0), "mpc", 3, 0, num_envs=3)
    assert [r.to_dict() for r in plain] == [r.to_dict() for r in exact]
    crowded = OPEN.replace(arena_size=8.0, pedestrian_number=10)
    plain = run_episodes(crowded, "mpc", 3, 0, num_envs=3)
    noisy = run_episodes(crowded.replace(sensing_noise=0.2, velocity_estimate="kalman"), "mpc", 3, 0, num_envs=3)
    assert len(noisy) == 3 and [r.to_dict() for r in noisy] != [r.to_dict() for r in plain]
