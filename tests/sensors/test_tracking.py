"""The robot's tracks (`marl_evo.sensors.tracking`) and the "full+memory" observation."""

from __future__ import annotations

import numpy as np
import pytest

from marl_evo.config import paper_ranges
from marl_evo.planning.predictive import PredictivePlanner
from marl_evo.sensors.observation import FullLayout, observation_size
from marl_evo.sensors.tracking import MEMORY_FEATURES
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.state import ROBOT

OPEN = paper_ranges().moderate().replace(room_number=0, pedestrian_number=10, end_on_collision=False)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_tracks_are_the_predictive_planners_memory(seed):
    """Both remember the same of every agent in range: last two velocities and turning points (the
    planner registers what it sees at step 0 already, so they agree from the second step on; the tracks
    do not take the starts as turning points, ``start_turns``)."""
    config = OPEN.replace(pedestrian_policy=0.3)
    planner = PredictivePlanner(sensing_range=config.lidar_range, start_turns=False)
    sim = CrowdSimulation(config, 1, controllers={"p": planner}, robot_controller="static", track_neighbours=True)
    sim.reset([seed])
    planner.reset(sim.state, np.array([0]))
    planner._observe(sim.state, 0, ROBOT)
    turned = 0
    for step in range(150):
        sim.step()
        planner._observe(sim.state, 0, ROBOT)
        if step < 1:
            continue
        m, s = planner._memory, sim.state
        np.testing.assert_array_equal(m["vel"][0], s.track_vel[0])
        np.testing.assert_array_equal(m["prev"][0], s.track_prev_vel[0])
        np.testing.assert_array_equal(m["n_turns"][0], s.track_n_turns[0])
        np.testing.assert_allclose(m["turns"][0], s.track_turns[0], atol=1e-12)
        turned = max(turned, int(s.track_n_turns[0].sum()))
    assert turned > 0  # the episodes have walkers that turn back


def test_the_memory_block_follows_the_full_observation_and_the_world_is_untouched():
    config = OPEN.replace(pedestrian_policy=0.5)
    with_tracks = CrowdSimulation(config, 2, robot_controller="static", track_neighbours=True)
    without = CrowdSimulation(config, 2, robot_controller="static")
    for sim in (with_tracks, without):
        sim.reset([4, 5])
    layout = FullLayout(config.lidar_beams, config.max_neighbours, memory=True)
    assert observation_size("full+memory", config.lidar_beams, config.max_neighbours) == layout.size
    assert layout.size == observation_size("full", config.lidar_beams, config.max_neighbours) + MEMORY_FEATURES * 10
    mask = np.zeros((2, with_tracks.num_agents), bool)
    mask[:, ROBOT] = True
    for _ in range(60):
        with_tracks.step()
        without.step()
        full = without.observe(mask, "full")
        memory = with_tracks.observe(mask, "full+memory")
        np.testing.assert_array_equal(memory[:, : full.shape[1]], full)  # the world steps as without tracks
        block = memory[:, layout.memory_block].reshape(2, -1, MEMORY_FEATURES)
        empty = full[:, layout.neighbours].reshape(2, -1, 7)[..., 6] == 0
        assert (block[empty] == 0).all()
    assert np.abs(block).sum() > 0


def _robot_observations(config, seed: int, steps: int):
    """(simulation, layout, the robot's "full+memory" observation after each step) of a standing robot."""
    sim = CrowdSimulation(config, 1, robot_controller="static", track_neighbours=True)
    sim.reset([seed])
    layout = FullLayout(config.lidar_beams, config.max_neighbours, memory=True)
    mask = np.zeros((1, sim.num_agents), bool)
    mask[0, ROBOT] = True
    for _ in range(steps):
        sim.step()
        yield sim, layout, sim.observe(mask, "full+memory")[0]


def test_a_circle_walkers_turn_rate_is_its_angular_speed():
    config = OPEN.replace(pedestrian_policy=1.0, pedestrian_number=12, map_family="open")
    checked = 0
    for sim, layout, obs in _robot_observations(config, 6, 40):
        rates = obs[layout.memory_block].reshape(-1, MEMORY_FEATURES)[:, 0]
        # the slots' agents: match each slot's relative position to the agents'
        rel = obs[layout.neighbours].reshape(-1, 7)[:, :2]
        s = sim.state
        for slot in np.flatnonzero(rates != 0):
            c, sn = np.cos(s.heading[0, ROBOT]), np.sin(s.heading[0, ROBOT])
            world = s.pos[0, ROBOT] + np.array([c * rel[slot, 0] - sn * rel[slot, 1], sn * rel[slot, 0] + c * rel[slot, 1]])
            agent = int(np.argmin(np.hypot(*(s.pos[0] - world).T)))
            assert s.circle_radius[0, agent] > 0  # only circle walkers turn steadily
            assert rates[slot] == pytest.approx(s.circle_omega[0, agent], rel=1e-4)
            checked += 1
    assert checked > 10


def test_a_pacing_walkers_turning_points_lie_ahead_on_its_line():
    config = OPEN.replace(pedestrian_policy=0.0, map_family="open")
    both = 0
    for _sim, layout, obs in _robot_observations(config, 7, 150):
        memory = obs[layout.memory_block].reshape(-1, MEMORY_FEATURES)
        neigh = obs[layout.neighbours].reshape(-1, 7)
        for slot in np.flatnonzero(memory[:, 1] == 1):
            # the point ahead lies on the walker's line of motion, at the distance given
            offset = memory[slot, 2:4] - neigh[slot, :2]
            assert np.hypot(*offset) == pytest.approx(memory[slot, 4], abs=0.31)
            if memory[slot, 5]:
                both += 1
                # a linear walker paces between its two points: it stands between them
                a, b = memory[slot, 2:4], memory[slot, 6:8]
                along = np.dot(neigh[slot, :2] - b, a - b) / np.dot(a - b, a - b)
                assert -0.05 <= along <= 1.05
    assert both > 10


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_a_linear_walkers_far_end_is_remembered_exactly(seed):
    """Once a scripted linear walker has turned back at the far end of its segment, the memory holds that
    end exactly (the step that reaches it carries its rest back along the line; `_turning_point`), and
    its start: rooms and speeds up to the paper's hardest, so that steps of 0.4 m end anywhere near an end."""
    rng = np.random.default_rng(seed)
    config = paper_ranges().sample(rng).replace(pedestrian_policy=0.0, end_on_collision=False)
    planner = PredictivePlanner()
    sim = CrowdSimulation(config, 1, controllers={"p": planner}, robot_controller="p")
    sim.reset([seed])
    start = sim.state.pos[0].copy()
    checked = 0
    for _ in range(60):
        done = sim.step().done[0, ROBOT]
        s = sim.state
        turns, n_turns = planner.memory.arrays["turns"][0], planner.memory.arrays["n_turns"][0]
        for j in np.flatnonzero((s.wp_count[0] == 2) & (n_turns == 2)):
            assert min(np.hypot(*(turns[j] - s.wp[0, j, 0]).T)) < 1e-9  # the far end
            assert min(np.hypot(*(turns[j] - start[j]).T)) < 1e-9  # the start
            checked += 1
        if done:
            break
    assert checked > 20
