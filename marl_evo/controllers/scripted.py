"""Scripted controllers: static, linear, circle, random walk, and straight to the goal.

Walkers follow the plan that the scenario drew for them (see `marl_evo.world.scenario`), read from
the world state, so one call moves every walker of a batch at once. By default they do not react to
the robot or to each other (like GA3C-CADRL's non-cooperative agents).
"""

from __future__ import annotations

import numpy as np

from marl_evo.controllers.base import Controller, register_controller
from marl_evo.rng import counter_uniform
from marl_evo.world.kinematics import velocity_to_action
from marl_evo.world.state import WorldState


@register_controller("static")
class Static(Controller):
    """Stands still."""

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        return np.zeros(state.pos.shape)


def follow_waypoints(state: WorldState, mask: np.ndarray) -> np.ndarray:
    """Advance walkers along their cyclic waypoint lists by ``walk_speed * dt`` and return the velocity
    [E, N, 2] that gets them there; a walker that reaches a waypoint within the step carries the rest
    of its step on towards the next one."""
    e_idx, n_idx = np.nonzero(mask & (state.wp_count > 0))
    velocity = np.zeros(state.pos.shape)
    if len(e_idx) == 0:
        return velocity
    dt = state.dt[e_idx]
    count = state.wp_count[e_idx, n_idx]
    index = state.wp_index[e_idx, n_idx]
    pos = state.pos[e_idx, n_idx]
    target = state.wp[e_idx, n_idx, index]
    step = state.walk_speed[e_idx, n_idx] * dt
    gap = target - pos
    dist = np.hypot(gap[:, 0], gap[:, 1])
    arrive = dist <= step
    nxt = np.where(arrive, (index + 1) % count, index)
    after = state.wp[e_idx, n_idx, nxt]
    onward = after - target
    onward_len = np.hypot(onward[:, 0], onward[:, 1])
    rest = np.minimum(step - dist, onward_len)
    unit_onward = onward / np.maximum(onward_len, 1e-12)[:, None]
    unit_gap = gap / np.maximum(dist, 1e-12)[:, None]
    disp = np.where(
        arrive[:, None],
        gap + rest[:, None] * unit_onward,
        step[:, None] * unit_gap,
    )
    state.wp_index[e_idx, n_idx] = nxt
    velocity[e_idx, n_idx] = disp / dt[:, None]
    return velocity


@register_controller("linear")
class Linear(Controller):
    """Walks back and forth between two points at a constant speed."""

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        return velocity_to_action(state, follow_waypoints(state, mask))


@register_controller("random_walk")
class RandomWalk(Controller):
    """Walks a chain of random nearby waypoints; every ``walk_period`` seconds it draws a new speed in
    [walk_speed_low, walk_speed_high] from the episode's counter-based stream."""

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        timer = state.walk_timer - state.dt[:, None]
        redraw = mask & (timer <= 0)
        if redraw.any():
            n = state.num_agents
            u = counter_uniform(state.key[:, None], state.step_count[:, None], np.arange(n)[None, :], 1)
            fresh = state.walk_speed_low + u * (state.walk_speed_high - state.walk_speed_low)
            state.walk_speed[redraw] = fresh[redraw]
            timer = np.where(redraw, timer + state.walk_period, timer)
        state.walk_timer[mask] = timer[mask]
        return velocity_to_action(state, follow_waypoints(state, mask))


@register_controller("circle")
class Circle(Controller):
    """Walks a circle (centre, radius, signed angular speed) at a constant speed."""

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        on_circle = mask & (state.circle_radius > 0)
        phase = state.circle_phase + state.circle_omega * state.dt[:, None]
        target = state.circle_center + state.circle_radius[..., None] * np.stack([np.cos(phase), np.sin(phase)], -1)
        velocity = np.where(on_circle[..., None], (target - state.pos) / state.dt[:, None, None], 0.0)
        state.circle_phase[on_circle] = phase[on_circle]
        return velocity_to_action(state, velocity)


@register_controller("straight")
class StraightToGoal(Controller):
    """Heads straight for its goal at full speed, slowing to stop on it; blind to everything else."""

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        gap = state.goal - state.pos
        dist = np.hypot(gap[..., 0], gap[..., 1])
        speed = np.minimum(state.v_max, dist / state.dt[:, None])
        velocity = gap / np.maximum(dist, 1e-12)[..., None] * speed[..., None]
        return velocity_to_action(state, np.where(mask[..., None], velocity, 0.0))
