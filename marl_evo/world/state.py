"""The batched world state: every array has leading axes [E environments, N agents].

Agent 0 of every environment is the robot; agents 1..n are its pedestrians; the rest are padding
(``present`` False) so that environments with different pedestrian counts share one batch. Walls are
padded the same way ([E, K, 4] with ``n_walls`` valid rows).

Every agent is a disc with unicycle kinematics (turn by at most ``max_turn``, then move at a speed in
[0, ``v_max``] for one step); pedestrians get ``max_turn = pi``, which makes them holonomic in effect.
Scripted walkers follow a plan stored here as data (waypoints and a speed, or a circle), so the
whole step stays vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

ROBOT = 0
"""Index of the robot in every environment."""

MAX_WAYPOINTS = 32
"""Waypoint slots per agent plan (random walkers cycle through them)."""


@dataclass(eq=False)
class WorldState:
    """Positions, kinematics, goals, plans and last-step events of a batch of environments."""

    # geometry
    walls: np.ndarray  # [E, K, 4] float64
    n_walls: np.ndarray  # [E] int64
    # agents
    pos: np.ndarray  # [E, N, 2]
    heading: np.ndarray  # [E, N]
    vel: np.ndarray  # [E, N, 2] velocity of the last step
    radius: np.ndarray  # [E, N]
    v_max: np.ndarray  # [E, N] largest speed (the robot's preferred speed)
    max_turn: np.ndarray  # [E, N] largest heading change per step
    goal: np.ndarray  # [E, N, 2]
    present: np.ndarray  # [E, N] bool: the agent exists (not padding)
    finished: np.ndarray  # [E, N] bool: reached its goal or ended; it stands still
    wall_blocked: np.ndarray  # [E, N] bool: walls stop it (False: it may walk through walls)
    # scripted plans
    wp: np.ndarray  # [E, N, W, 2] waypoints
    wp_count: np.ndarray  # [E, N] int64, number of valid waypoints (cycled through)
    wp_index: np.ndarray  # [E, N] int64, current target waypoint
    walk_speed: np.ndarray  # [E, N] current walking speed of a scripted walker
    walk_speed_low: np.ndarray  # [E, N] range a new speed is drawn from every period
    walk_speed_high: np.ndarray  # [E, N]
    walk_period: np.ndarray  # [E, N] seconds between speed draws (inf: constant speed)
    walk_timer: np.ndarray  # [E, N] seconds left until the next draw
    circle_center: np.ndarray  # [E, N, 2]
    circle_radius: np.ndarray  # [E, N]
    circle_omega: np.ndarray  # [E, N] angular speed [rad/s], signed
    circle_phase: np.ndarray  # [E, N] current angle on the circle
    # time and last-step events
    key: np.ndarray  # [E] uint64 key of each episode's counter-based random stream
    dt: np.ndarray  # [E] step length [s]
    step_count: np.ndarray  # [E] int64
    wall_contact: np.ndarray  # [E, N] bool: last step's motion was stopped by a wall
    static_clearance: np.ndarray  # [E, N] distance from the disc to the nearest wall
    pair_clearance: np.ndarray  # [E, N, N] surface distance between discs (+inf on the diagonal)
    # the robot's tracks of the others (`marl_evo.sensors.tracking`; kept only for "full+memory" observations)
    track_vel: np.ndarray  # [E, N, 2] last observed velocity
    track_prev_vel: np.ndarray  # [E, N, 2] the one before
    track_turns: np.ndarray  # [E, N, 2, 2] the last two points where it turned back, newest first
    track_n_turns: np.ndarray  # [E, N] int64, how many of them (0..2)
    track_seen: np.ndarray  # [E, N] bool: seen at least once this episode

    @property
    def num_envs(self) -> int:
        return self.pos.shape[0]

    @property
    def num_agents(self) -> int:
        return self.pos.shape[1]

    @classmethod
    def zeros(cls, num_envs: int, num_agents: int, num_walls: int) -> WorldState:
        e, n, k, w = num_envs, num_agents, max(1, num_walls), MAX_WAYPOINTS
        f = np.zeros
        return cls(
            walls=f((e, k, 4)),
            n_walls=f(e, np.int64),
            pos=f((e, n, 2)),
            heading=f((e, n)),
            vel=f((e, n, 2)),
            radius=f((e, n)),
            v_max=f((e, n)),
            max_turn=f((e, n)),
            goal=f((e, n, 2)),
            present=f((e, n), bool),
            finished=f((e, n), bool),
            wall_blocked=np.ones((e, n), bool),
            wp=f((e, n, w, 2)),
            wp_count=f((e, n), np.int64),
            wp_index=f((e, n), np.int64),
            walk_speed=f((e, n)),
            walk_speed_low=f((e, n)),
            walk_speed_high=f((e, n)),
            walk_period=np.full((e, n), np.inf),
            walk_timer=np.full((e, n), np.inf),
            circle_center=f((e, n, 2)),
            circle_radius=f((e, n)),
            circle_omega=f((e, n)),
            circle_phase=f((e, n)),
            key=f(e, np.uint64),
            dt=np.full(e, 0.2),
            step_count=f(e, np.int64),
            wall_contact=f((e, n), bool),
            static_clearance=np.full((e, n), np.inf),
            pair_clearance=np.full((e, n, n), np.inf),
            track_vel=f((e, n, 2)),
            track_prev_vel=f((e, n, 2)),
            track_turns=f((e, n, 2, 2)),
            track_n_turns=f((e, n), np.int64),
            track_seen=f((e, n), bool),
        )

    def copy(self) -> WorldState:
        return WorldState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def grow(self, num_agents: int, num_walls: int) -> WorldState:
        """A copy with room for at least ``num_agents`` agents and ``num_walls`` walls per environment."""
        n = max(num_agents, self.num_agents)
        k = max(num_walls, self.walls.shape[1])
        if n == self.num_agents and k == self.walls.shape[1]:
            return self
        out = WorldState.zeros(self.num_envs, n, k)
        for f in fields(self):
            src, dst = getattr(self, f.name), getattr(out, f.name)
            index = tuple(slice(0, s) for s in src.shape)
            dst[index] = src
        return out

    def env_slice(self, env: int) -> WorldState:
        """Environment ``env`` alone, as a batch of one (views, not copies)."""
        return WorldState(**{f.name: getattr(self, f.name)[env : env + 1] for f in fields(self)})
