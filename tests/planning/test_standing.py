"""Standing agents as temporary obstacles: the tracker, plans around them, the MPC told of them."""

from __future__ import annotations

import numpy as np
from shapely.geometry import box

from marl_evo import EnvConfig
from marl_evo.controllers.classical import SamplingMPC
from marl_evo.evaluation.rollout import run_episodes
from marl_evo.maps import Map
from marl_evo.planning.global_planner import GlobalPlanner
from marl_evo.planning.standing import StandingTracker
from marl_evo.world.state import WorldState


def corridor_state(blocker=(5.0, 1.5), blocker_radius: float = 0.4) -> WorldState:
    """A 10 x 3 m room, the robot (agent 0) at its west end heading for its east end, agent 1 on the way."""
    walls = Map(box(0, 0, 10, 3), "test").walls
    state = WorldState.zeros(1, 2, len(walls))
    state.walls[0, : len(walls)] = walls
    state.n_walls[0] = len(walls)
    state.pos[0] = [(1.0, 1.5), blocker]
    state.goal[0] = [(9.0, 1.5), blocker]
    state.radius[0] = [0.5, blocker_radius]
    state.present[0] = True
    state.dt[0] = 0.2
    state.key[0] = 3
    return state


def test_tracker_counts_agents_still_for_the_still_time():
    state = corridor_state()
    tracker = StandingTracker(still_time=1.0)
    for step in range(6):
        state.step_count[0] = step
        state.pos[0, 0, 0] = 1.0 + 0.2 * step  # the robot walks, agent 1 stands
        standing = tracker.update(state)
    np.testing.assert_array_equal(standing[0], [False, True])
    state.pos[0, 1, 1] += 0.3  # agent 1 steps off: moving again
    state.step_count[0] = 6
    assert not tracker.update(state)[0, 1]
    tracker.reset(np.array([0]))
    state.step_count[0] = 0  # a new episode starts its clock again
    assert not tracker.update(state).any()


def test_plan_goes_around_a_standing_agent_and_replans_when_it_moves_off():
    state = corridor_state()
    mask = np.array([[True, False]])
    standing = np.array([[False, True]])
    planner = GlobalPlanner()
    planner.update(state, mask)
    straight = planner.plan_of(0, 0)
    assert np.abs(straight[:, 1] - 1.5).max() < 1e-6  # walls alone: straight through agent 1
    planner.update(state, mask, standing)  # agent 1 now known to stand: it blocks the plan, replanned
    around = planner.plan_of(0, 0)
    gap = np.hypot(around[:, 0] - 5.0, around[:, 1] - 1.5)
    assert gap.min() >= 0.4 + 0.5 - 0.02 and planner.replans == 1
    planner.update(state, mask, standing)  # nothing changed: no replan
    assert planner.replans == 1
    planner.update(state, mask, np.zeros_like(standing))  # it walks off
    assert planner.replans == 2 and np.abs(planner.plan_of(0, 0)[:, 1] - 1.5).max() < 1e-6


def test_mpc_unchanged_without_standing_and_told_of_them_routes_around():
    state = corridor_state(blocker=(2.2, 1.5))
    state.heading[0, 0] = 0.0
    state.v_max[0] = 1.0
    state.max_turn[0] = np.pi / 6
    mask = np.array([[True, False]])
    mpc = SamplingMPC()
    np.testing.assert_array_equal(mpc.act(state, mask, None), mpc.act(state, mask, None, standing=None))
    told = mpc.act(state, mask, None, standing=np.array([[False, True]]))
    assert told[0, 0, 1] != 0.0  # it turns off the line through the standing agent


def test_wp_mpc_among_standing_pedestrians_reaches_goals():
    config = EnvConfig.from_toml("envs/paper_moderate.toml")
    records = run_episodes(config, "wp+mpc", 8, 0, pedestrian_policy="static", num_envs=8)
    assert sum(r.success for r in records) >= 7
