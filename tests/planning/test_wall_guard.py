"""The navigator's wall guard (``wp+guard+SPEC``): a step that would run into a wall of the scan is cut."""

from __future__ import annotations

import numpy as np
import pytest

from marl_evo import EnvConfig
from marl_evo.controllers.base import Controller
from marl_evo.planning.navigator import WaypointNavigator
from marl_evo.planning.wall_guard import GUARD_MARGIN, free_travel, guard_speeds
from marl_evo.policies.registry import load, split_navigator
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.geometry import lidar_scan

ROOMS = EnvConfig(room_number=4, pedestrian_number=0)


def _scan_of_wall(x: float, beams: int = 360, max_range: float = 6.0) -> np.ndarray:
    """The walls-only scan [1, B] of an agent at the origin heading along +x, a long wall at x."""
    walls = np.array([[[x, -20.0, x, 20.0]]])
    return lidar_scan(np.zeros((1, 1, 2)), np.zeros((1, 1)), np.ones((1, 1), bool), walls, np.array([1]),
                      np.zeros((1, 1, 2)), np.zeros((1, 1)), np.zeros((1, 1), bool), beams, max_range)[:, 0]


@pytest.mark.parametrize("angle", [0.0, 0.3, -0.45, 1.0])
def test_free_travel_to_a_straight_wall_is_the_distance_less_the_clearance(angle):
    radius = 0.5
    ranges = _scan_of_wall(2.0)
    travel = free_travel(ranges, np.array([angle]), np.array([radius]), 6.0)[0]
    exact = (2.0 - radius - GUARD_MARGIN) / np.cos(angle)  # the disc's edge reaches x = 2 - margin
    # between two beams the run to the wall is a little longer (second order in the beams' spacing);
    # the margin keeps even that short of contact
    assert exact - 0.01 <= travel <= exact + 1e-3
    assert travel < (2.0 - radius) / np.cos(angle)


def test_nothing_in_the_way_leaves_the_speed_as_it_is():
    ranges = _scan_of_wall(2.0)
    assert free_travel(ranges, np.array([np.pi]), np.array([0.5]), 6.0)[0] == np.inf  # moving away
    assert np.isinf(free_travel(np.full((1, 360), 6.0), np.array([0.0]), np.array([0.5]), 6.0)[0])
    speeds = guard_speeds(ranges, np.array([1.0, 0.5]), np.array([np.pi, 0.0]), np.array([0.5, 0.5]),
                          np.array([0.2, 0.2]), 6.0)
    np.testing.assert_allclose(speeds, [1.0, 0.5])  # 0.1 m of a 1.45 m free run


def test_a_disc_at_the_wall_may_turn_but_not_advance_into_it():
    radius = 0.5
    ranges = _scan_of_wall(radius + GUARD_MARGIN / 2)
    speed = guard_speeds(np.vstack([ranges, ranges]), np.array([1.0, 1.0]), np.array([0.0, np.pi / 2 + 0.2]),
                         np.full(2, radius), np.full(2, 0.2), 6.0)
    assert speed[0] == 0.0 and speed[1] == 1.0  # straight at it: stop; turned away from it: go on


class RandomDriver(Controller):
    """Full speed, straight on, and a random heading change one step in five: it runs into walls and
    pushes on unless stopped."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, state, mask, obs):
        actions = np.zeros(state.pos.shape)
        actions[..., 0] = state.v_max
        turn = self.rng.uniform(-1.0, 1.0, state.pos.shape[:2]) * (self.rng.random(state.pos.shape[:2]) < 0.2)
        actions[..., 1] = turn * state.max_turn
        return actions


def _drive(guard: bool, seed: int, steps: int = 100, envs: int = 16) -> tuple[int, float]:
    """(episodes with a wall contact, mean distance driven [m]) of the random driver in four rooms."""
    nav = WaypointNavigator(RandomDriver(seed), wall_guard=guard)
    sim = CrowdSimulation(ROOMS, envs, controllers={"nav": nav}, robot_controller="nav")
    sim.reset(list(range(seed, seed + envs)))
    touched = np.zeros(envs, bool)
    driven = np.zeros(envs)
    for _ in range(steps):
        before = sim.state.pos[:, 0].copy()
        sim.step()
        touched |= sim.state.wall_contact[:, 0]
        driven += np.hypot(*(sim.state.pos[:, 0] - before).T)
    return int(touched.sum()), float(driven.mean())


@pytest.mark.parametrize("seed", [3, 40, 500])
def test_the_guard_keeps_a_random_driver_off_the_walls(seed):
    """A robot driving at random through four rooms touches a wall in most episodes; guarded, in none,
    and it still drives (16 episodes x 100 steps a seed)."""
    touched, _ = _drive(False, seed)
    guarded, driven = _drive(True, seed)
    assert touched >= 8 and guarded == 0
    assert driven > 3.0


def test_guard_specs():
    policy = load("wp+guard+mpc", ROOMS)
    assert policy.spec == "wp+guard+mpc" and policy.wall_guard and not policy.walls_as_neighbours
    assert policy.as_controller().wall_guard
    assert not load("wp+mpc", ROOMS).as_controller().wall_guard
    both = load("wp+walls+guard+straight", ROOMS)
    assert both.spec == "wp+guard+walls+straight" and both.wall_guard and both.walls_as_neighbours
    assert split_navigator("wp+guard+policies/ppo_rooms.pt") == ("wp+guard+", "policies/ppo_rooms.pt")
    for bad in ("wp+guard+", "wp+guard+guard+mpc", "wp+guard+wp+mpc"):
        with pytest.raises(ValueError, match="wraps one policy"):
            load(bad, ROOMS)
