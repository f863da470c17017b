"""The robot's tracks of the other agents: what it remembers of their motion, for the "full+memory" observation.

The scripted walkers are predictable from their history, not from one snapshot: a circle walker keeps
its turn rate, a linear walker paces one segment between two turning points. The `predictive` planner
(`marl_evo.planning.predictive`) keeps such a memory of its own; this module keeps the same memory in
the world state (the ``track_*`` arrays of `marl_evo.world.state.WorldState`), so that it is saved,
restored and copied with the episode, and a learned policy can read it in its observation.

Each step, for every agent within ``sensing_range`` of the robot (the robot's sensor keeps the
identities of what it sees), `update_tracks` records

* its last two observed velocities (``track_vel``, ``track_prev_vel``): a turn rate;
* the last two points where it was seen to turn back (``track_turns``, newest first, and how many:
  ``track_n_turns``): an agent that reverses (its velocity turns by more than 120 degrees in one step)
  reached the extreme point of its old line within its last two steps (`_turning_point`).

An agent out of range keeps what was last seen of it. The robot itself and absent agents are never
tracked. Tracks start empty with every episode (`marl_evo.world.core.load_scenario`).
"""

from __future__ import annotations

import numpy as np

from marl_evo.world.kinematics import wrap_angle
from marl_evo.world.state import ROBOT, WorldState

__all__ = ["MAX_TURN_RATE", "MEMORY_FEATURES", "MIN_SPEED", "ON_LINE", "memory_features", "remember", "steady_turn",
           "turning_points_ahead", "update_tracks"]

MIN_SPEED = 0.05
"""Speed [m/s] below which an observed velocity has no direction."""
TURN_BACK_COS = -0.5
"""A velocity that turns so that cos(angle) < this in one step is a turn back (more than 120 degrees)."""
ON_LINE = 0.3
"""Distance [m] from an agent's line of motion within which a remembered turning point lies on it."""
MAX_TURN_RATE = 0.6
"""Heading change [rad per step] above which a change of direction is a turn back, not a curve."""

MEMORY_FEATURES = 8
"""Per neighbour slot of the "full+memory" observation (see `memory_features`)."""


def update_tracks(state: WorldState, sensing_range: float) -> None:
    """Update the robot's tracks after a step (in place; see the module docstring)."""
    rel = state.pos - state.pos[:, ROBOT : ROBOT + 1]
    near = state.present & (np.hypot(rel[..., 0], rel[..., 1]) <= sensing_range)
    near[:, ROBOT] = False
    remember(state.pos, state.vel, near, state.dt[:, None], state.track_vel, state.track_prev_vel,
             state.track_turns, state.track_n_turns, state.track_seen)


def remember(pos: np.ndarray, v: np.ndarray, near: np.ndarray, dt: np.ndarray | float, vel: np.ndarray,
             prev: np.ndarray, turns: np.ndarray, n_turns: np.ndarray, seen: np.ndarray) -> None:
    """One step of a memory of agents [..., N] (any leading axes), in place: the agents ``near`` now, at
    ``pos`` with last-step velocity ``v`` (``dt`` broadcast to [..., N]), update their last two
    velocities (``vel``, ``prev``), turning points (``turns`` [..., N, 2, 2], newest first, and
    ``n_turns``) and ``seen``; the others keep what was last seen. The robot's tracks and the
    `predictive` planner's own memory are both kept by it."""
    old = vel
    dot = (v * old).sum(axis=-1)
    norms = np.hypot(v[..., 0], v[..., 1]) * np.hypot(old[..., 0], old[..., 1])
    back = near & seen & (norms > MIN_SPEED**2) & (dot < TURN_BACK_COS * norms)
    if back.any():
        turns[back, 1] = turns[back, 0]
        turns[back, 0] = _turning_point(pos[back], v[back], old[back], np.broadcast_to(dt, back.shape)[back])
        n_turns[back] = np.minimum(2, n_turns[back] + 1)
    prev[...] = np.where((near & seen)[..., None], old, v)
    vel[...] = np.where(near[..., None], v, old)
    seen |= near


def _turning_point(pos: np.ndarray, v: np.ndarray, old: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Where agents [k] at ``pos`` that turned back within their last two steps (velocities ``old``
    then ``v`` [k, 2], step lengths ``dt`` [k]) reached the end of their line: an agent that walks at
    one speed s and reflects at the end E covers 2 s dt in the two steps, ``E - x_a`` out and ``E - pos``
    back along its line, x_a being where it was two steps ago; so E lies (2 s dt + (x_a - pos) . u) / 2
    beyond ``pos`` along the outbound direction u. Exact for the scripted walkers, whose step that
    reaches an end carries its rest back along the line: the step shows a reduced speed, forward (the
    turn is seen one step later, the full step back at speed s) or backward (seen at once, after a full
    step out). Never behind ``pos``."""
    so = np.hypot(old[:, 0], old[:, 1])
    sv = np.hypot(v[:, 0], v[:, 1])
    full = np.maximum(so, sv) * dt  # s dt: the faster of the two steps was a whole one
    u = np.where((so >= sv)[:, None], old / np.maximum(so, 1e-12)[:, None], -v / np.maximum(sv, 1e-12)[:, None])
    back = -(v + old) * dt[:, None]  # x_a - pos
    ahead = np.maximum(0.5 * (2.0 * full + (back * u).sum(axis=1)), 0.0)
    return pos + ahead[:, None] * u


def steady_turn(delta: np.ndarray, speed: np.ndarray, prev_speed: np.ndarray) -> np.ndarray:
    """The change of direction ``delta`` [rad per step] between an agent's last two observed velocities
    (of ``speed`` and ``prev_speed``) where it is a steady turn, else 0: both faster than `MIN_SPEED`,
    the speed changed by at most a tenth, and the direction by at most `MAX_TURN_RATE` (more is a turn
    back). A circle walker keeps this turn rate."""
    steady = ((speed >= MIN_SPEED) & (prev_speed >= MIN_SPEED) & (np.abs(delta) <= MAX_TURN_RATE)
              & (np.abs(speed - prev_speed) <= 0.1 * speed))
    return np.where(steady, delta, 0.0)


def turning_points_ahead(pos: np.ndarray, unit: np.ndarray, turns: np.ndarray, n_turns: np.ndarray) -> np.ndarray:
    """[..., 2] the distance along its line of motion (through ``pos`` [..., 2], direction ``unit``) from
    an agent to each of its remembered turning points ``turns`` [..., 2, 2] (the first ``n_turns``) that
    lies ahead on that line, within `ON_LINE` of it; inf for the others."""
    rel = turns - pos[..., None, :]
    along = rel[..., 0] * unit[..., None, 0] + rel[..., 1] * unit[..., None, 1]
    off = np.abs(rel[..., 0] * unit[..., None, 1] - rel[..., 1] * unit[..., None, 0])
    ahead = (np.arange(2) < n_turns[..., None]) & (along > 0.0) & (off < ON_LINE)
    return np.where(ahead, along, np.inf)

def memory_features(state: WorldState, e_idx: np.ndarray, others: np.ndarray, heading: np.ndarray,
                    origin: np.ndarray) -> np.ndarray:
    """[M, S, 8] what the tracks say of the agents ``others`` [M, S] (indices into the agent axis of
    environments ``e_idx`` [M]), in frames at ``origin`` [M, 2] with ``heading`` [M]:

    | index | what |
    | --- | --- |
    | 0 | turn rate [rad/s]: the change of direction between the last two observed velocities over dt (0 when either is slower than `MIN_SPEED`, the speed changed by more than a tenth, or it turned by more than `MAX_TURN_RATE` in a step) |
    | 1 | 1 if a remembered turning point lies ahead on its line of motion (within `ON_LINE`), else 0 |
    | 2, 3 | that point's position in the frame [m] (the nearest ahead; zeros without one) |
    | 4 | its distance ahead along the line [m] |
    | 5 | 1 if the other remembered turning point exists (the agent paces between the two), else 0 |
    | 6, 7 | that other point's position in the frame [m] (zeros without one) |
    """
    m, s = others.shape
    out = np.zeros((m, s, MEMORY_FEATURES))
    if m == 0 or s == 0:
        return out
    rows = e_idx[:, None]
    vel = state.track_vel[rows, others]
    prev = state.track_prev_vel[rows, others]
    pos = state.pos[rows, others]
    speed = np.hypot(vel[..., 0], vel[..., 1])
    prev_speed = np.hypot(prev[..., 0], prev[..., 1])
    omega = wrap_angle(np.arctan2(vel[..., 1], vel[..., 0]) - np.arctan2(prev[..., 1], prev[..., 0]))
    out[..., 0] = steady_turn(omega, speed, prev_speed) / state.dt[e_idx][:, None]
    turns = state.track_turns[rows, others]  # [M, S, 2, 2]
    n_turns = state.track_n_turns[rows, others]
    unit = vel / np.maximum(speed, 1e-12)[..., None]
    dist = np.where((speed >= MIN_SPEED)[..., None], turning_points_ahead(pos, unit, turns, n_turns), np.inf)
    first = np.argmin(dist, axis=-1)  # [M, S]
    ahead_dist = np.take_along_axis(dist, first[..., None], -1)[..., 0]
    has = np.isfinite(ahead_dist)
    other = 1 - first
    point = np.take_along_axis(turns, first[..., None, None].repeat(2, -1), -2)[..., 0, :]
    second = np.take_along_axis(turns, other[..., None, None].repeat(2, -1), -2)[..., 0, :]
    has_second = has & (n_turns >= 2)
    c, s_ = np.cos(heading)[:, None], np.sin(heading)[:, None]

    def frame(p: np.ndarray) -> np.ndarray:
        d = p - origin[:, None, :]
        return np.stack([c * d[..., 0] + s_ * d[..., 1], -s_ * d[..., 0] + c * d[..., 1]], axis=-1)

    out[..., 1] = has
    out[..., 2:4] = np.where(has[..., None], frame(point), 0.0)
    out[..., 4] = np.where(has, ahead_dist, 0.0)
    out[..., 5] = has_second
    out[..., 6:8] = np.where(has_second[..., None], frame(second), 0.0)
    return out
