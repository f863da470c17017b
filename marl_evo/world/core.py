"""The batched simulation core: load episodes into environment slots, and step every environment at once.

`step` applies unicycle kinematics to every agent of every environment (turn, then move), stops motion
into walls at contact with a continuous sweep, and refreshes the events the rest of the package reads
(wall contacts, clearances to walls and between agents). There is no Python loop over agents or
environments: the geometry runs in compiled kernels (`marl_evo.world.geometry`).
"""

from __future__ import annotations

import numpy as np

from marl_evo.world.geometry import pairwise_clearance, segment_distance, sweep_discs
from marl_evo.world.kinematics import wrap_angle
from marl_evo.world.scenario import Scenario
from marl_evo.world.state import MAX_WAYPOINTS, ROBOT, WorldState


def load_scenario(state: WorldState, env: int, scenario: Scenario) -> WorldState:
    """Write ``scenario`` into environment slot ``env``; returns the state (grown if it needed room)."""
    walls = scenario.map.walls
    state = state.grow(scenario.num_agents, len(walls))
    n = scenario.num_agents
    state.walls[env] = 0.0
    state.walls[env, : len(walls)] = walls
    state.n_walls[env] = len(walls)
    state.present[env] = False
    state.present[env, :n] = True
    state.finished[env] = False
    state.vel[env] = 0.0
    state.wp_index[env] = 0
    state.wp_count[env] = 0
    state.circle_radius[env] = 0.0
    state.walk_period[env] = np.inf
    state.walk_timer[env] = np.inf
    agents, plans = scenario.agents, [a.plan for a in scenario.agents]
    state.pos[env, :n] = [a.position for a in agents]
    state.heading[env, :n] = [a.heading for a in agents]
    state.radius[env, :n] = [a.radius for a in agents]
    state.v_max[env, :n] = [a.v_max for a in agents]
    state.max_turn[env, :n] = [a.max_turn for a in agents]
    state.goal[env, :n] = [a.goal for a in agents]
    state.wall_blocked[env, :n] = [a.wall_blocked for a in agents]
    for i, plan in enumerate(plans):
        k = min(len(plan.waypoints), MAX_WAYPOINTS)
        state.wp[env, i, :k] = plan.waypoints[:k]
        state.wp_count[env, i] = k
    state.walk_speed[env, :n] = [p.speed for p in plans]
    state.walk_speed_low[env, :n] = [p.speed_range[0] for p in plans]
    state.walk_speed_high[env, :n] = [p.speed_range[1] for p in plans]
    state.walk_period[env, :n] = state.walk_timer[env, :n] = [p.period for p in plans]
    state.circle_center[env, :n] = [p.circle_center for p in plans]
    state.circle_radius[env, :n] = [p.circle_radius for p in plans]
    state.circle_omega[env, :n] = [p.circle_omega for p in plans]
    state.circle_phase[env, :n] = [p.circle_phase for p in plans]
    # padding agents sit far away, so no kernel ever sees them even if a mask were missed
    state.pos[env, n:] = 1e6
    state.radius[env, n:] = 0.0
    state.key[env] = scenario.key
    state.dt[env] = scenario.config.dt
    state.step_count[env] = 0
    state.wall_contact[env] = False
    state.track_vel[env] = state.track_prev_vel[env] = 0.0
    state.track_turns[env] = 0.0
    state.track_n_turns[env] = 0
    state.track_seen[env] = False
    refresh_clearances(state, np.array([env]))
    return state


def refresh_clearances(state: WorldState, envs: np.ndarray | None = None) -> None:
    """Recompute clearances to walls and between agents (for all environments, or some)."""
    if envs is None:
        dist, _ = segment_distance(state.pos, state.walls, state.n_walls)
        state.static_clearance[:] = np.where(state.present, dist - state.radius, np.inf)
        state.pair_clearance[:] = pairwise_clearance(state.pos, state.radius, state.present)
        return
    dist, _ = segment_distance(state.pos[envs], state.walls[envs], state.n_walls[envs])
    state.static_clearance[envs] = np.where(state.present[envs], dist - state.radius[envs], np.inf)
    state.pair_clearance[envs] = pairwise_clearance(state.pos[envs], state.radius[envs], state.present[envs])


def check_actions(actions: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Actions as float64 [E, N, 2]; NaN, inf or a wrong shape is an error (out-of-range is clipped)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"actions have shape {a.shape}; expected {shape} (speed, heading change per agent)")
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"action at index {tuple(int(i) for i in bad)} is {a[tuple(bad)]}: actions must be finite")
    return a


def step_world(state: WorldState, actions: np.ndarray) -> None:
    """Advance every environment by one step of its dt, in place.

    ``actions`` [E, N, 2] = (speed, heading change), clipped to [0, v_max] and [-max_turn, max_turn].
    Absent and finished agents stand still; agents with ``wall_blocked`` stop at contact with a wall.
    """
    speed = np.clip(actions[..., 0], 0.0, state.v_max)
    turn = np.clip(actions[..., 1], -state.max_turn, state.max_turn)
    movers = state.present & ~state.finished
    heading = np.where(movers, wrap_angle(state.heading + turn), state.heading)
    step = np.where(movers, speed, 0.0) * state.dt[:, None]
    disp = np.stack([step * np.cos(heading), step * np.sin(heading)], axis=-1)
    frac = sweep_discs(state.pos, disp, state.radius, movers & state.wall_blocked, state.walls, state.n_walls)
    moved = disp * frac[..., None]
    state.pos += moved
    state.heading[:] = heading
    state.vel[:] = moved / state.dt[:, None, None]
    state.wall_contact[:] = frac < 1.0
    state.step_count += 1
    refresh_clearances(state)


def robot_dynamic_clearance(state: WorldState) -> np.ndarray:
    """[E] clearance from the robot to the nearest other agent."""
    return state.pair_clearance[:, ROBOT].min(axis=1)
