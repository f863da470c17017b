"""The navigator's crowd guard (``wp+crowd+SPEC``): an action predicted to run into another agent is replaced."""

from __future__ import annotations

import numpy as np

from marl_evo import EnvConfig, paper_ranges
from marl_evo.evaluation.rollout import run_seeds
from marl_evo.planning.crowd_guard import _first_contact, guard_crowd
from marl_evo.planning.predictive import CrowdMemory, PredictivePlanner
from marl_evo.simulation import CrowdSimulation

OPEN = EnvConfig(room_number=0, pedestrian_number=1, end_on_collision=False)


def _head_on(gap: float = 2.0, walker_speed: float = 1.0):
    """An open-arena world: the robot in the middle heading +x, one walker ``gap`` m ahead walking at it."""
    sim = CrowdSimulation(OPEN, 1, robot_controller="static")
    sim.reset([0])
    s = sim.state
    c = OPEN.arena_size / 2
    s.pos[0, 0] = (c, c)
    s.heading[0, 0] = 0.0
    s.pos[0, 1] = (c + gap, c)
    s.vel[0, 1] = (-walker_speed, 0.0)
    s.goal[0, 0] = (c + 5.0, c)
    return s


def test_an_action_into_an_oncoming_walker_is_replaced_by_one_that_keeps_clear():
    state = _head_on()
    e, n = np.array([0]), np.array([0])
    v_max = float(state.v_max[0, 0])
    speed, turn = guard_crowd(state, e, n, np.array([v_max]), np.array([0.0]), horizon=5)
    assert (speed[0], turn[0]) != (v_max, 0.0)
    first = _first_contact(state, e, n, speed[:, None], turn[:, None], 5, 0.05)
    assert first[0, 0] == 6  # no predicted contact within the horizon


def test_a_safe_action_passes_unchanged():
    state = _head_on()
    e, n = np.array([0]), np.array([0])
    max_turn = float(state.max_turn[0, 0])
    state.vel[0, 1] = (0.0, 1.0)  # the walker crosses far ahead, away from the robot's line
    state.pos[0, 1] += (2.0, 1.5)
    speed, turn = guard_crowd(state, e, n, np.array([0.7]), np.array([0.3 * max_turn]), horizon=5)
    assert speed[0] == 0.7 and turn[0] == 0.3 * max_turn


def test_the_guard_memory_is_the_predictive_planners_own():
    """Step by step over an episode among walkers, the crowd guard's memory equals the `predictive`
    planner's (the same `remember`, the same starting turning points)."""
    config = paper_ranges().moderate().replace(end_on_collision=False)
    planner = PredictivePlanner()
    sim = CrowdSimulation(config, 2, controllers={"p": planner}, robot_controller="p")
    sim.reset([11, 12])
    memory = CrowdMemory()
    mask = np.zeros(sim.state.pos.shape[:2], bool)
    mask[:, 0] = True
    e_idx, n_idx = np.nonzero(mask)
    for _ in range(30):
        memory.predict(sim.state, e_idx, memory.observe(sim.state, e_idx, n_idx), 8)
        sim.step()
        for key in ("vel", "prev", "turns", "n_turns", "seen"):
            np.testing.assert_array_equal(memory.arrays[key], planner._memory[key], err_msg=key)


def test_the_crowd_guard_keeps_a_straight_driver_out_of_collisions():
    """Driving straight at its waypoints through two rooms with 15 walkers the robot collides in almost
    every episode; with the crowd guard in fewer, and it succeeds more often (24 episodes)."""
    config = paper_ranges().moderate().replace(room_number=2, pedestrian_number=15)
    seeds = list(range(24))
    plain = run_seeds(config, "wp+straight", seeds)
    guarded = run_seeds(config, "wp+crowd+straight", seeds)
    hit = lambda records: sum(r.pedestrian_collisions > 0 for r in records)
    assert hit(plain) >= 20 and hit(guarded) < hit(plain)
    assert sum(r.success for r in guarded) >= sum(r.success for r in plain) + 3
