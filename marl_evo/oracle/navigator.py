"""`OracleController`: the robot drives the certified space-time path (privileged: it knows the future).

At the start of each episode it records the pedestrians' future (`marl_evo.oracle.future`).

* A holonomic robot (``robot_max_turn`` = pi) drives the certified path of
  `marl_evo.oracle.ceiling.certified_path` exactly, one point per step, and so succeeds on exactly the
  certified episodes; with no certified path it drives to the reachable point nearest the goal and waits.
* A robot that turns at a limited rate cannot follow such a path. For it the controller computes a
  space-time time-to-go field over the whole episode (`marl_evo.oracle.reach.time_to_go`, on a
  ``field_resolution`` grid, the pedestrians' discs grown by ``field_margin``) and steers over it with
  its own kinematics (`marl_evo.oracle.steer`), checking every rolled-out position against where the
  pedestrians will really be.

It is a reference row in tables (privileged: no navigator can know the future), and a teacher.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from marl_evo.controllers.base import Controller
from marl_evo.oracle.ceiling import DEFAULT_REFINE, DEFAULT_RESOLUTION, certified_path, scenario_problem
from marl_evo.oracle.future import record_futures
from marl_evo.oracle.reach import UNREACHABLE, move_offsets, move_widths, static_time_to_go, time_to_go
from marl_evo.oracle.solve import make_grid, wall_distance
from marl_evo.oracle.steer import steer
from marl_evo.world.kinematics import wrap_angle
from marl_evo.world.state import ROBOT, WorldState


class OracleController(Controller):
    """Drives the robot along the certified path of its episode (see the module docstring)."""

    name = "oracle"
    observation = None

    def __init__(self, resolution: float = DEFAULT_RESOLUTION, refine: int = DEFAULT_REFINE,
                 replan_distance: float = 0.1, replan_every: int = 5,
                 field_resolution: float = 0.1, field_margin: float = 0.0, wall_margin: float = 0.02,
                 ped_margin: float = 0.02, hold: int = 8, commit: int = 3) -> None:
        self.commit = int(commit)
        self.field_resolution = float(field_resolution)
        self.field_margin = float(field_margin)
        self.wall_margin = float(wall_margin)
        self.ped_margin = float(ped_margin)
        self.hold = int(hold)
        self._fields: dict[int, Any] = {}
        self.resolution = float(resolution)
        self.refine = int(refine)
        self.replan_distance = float(replan_distance)
        self.replan_every = int(replan_every)
        self._problems: dict[int, Any] = {}
        self._paths: dict[int, tuple[int, np.ndarray]] = {}
        self._last_plan: dict[int, int] = {}
        self.replans = 0

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        raise ValueError("the oracle controller plans on the episode as drawn: run it in a CrowdSimulation")

    def load_episodes(self, state: WorldState, envs: np.ndarray, scenarios: Sequence[Any]) -> None:
        futures = record_futures(list(scenarios))
        for env, scenario, future in zip(np.asarray(envs).tolist(), scenarios, futures):
            problem = scenario_problem(scenario, future)
            self._problems[env] = problem
            self._last_plan[env] = 0
            if float(state.max_turn[env, ROBOT]) >= np.pi - 1e-9:
                self._paths[env] = (0, self._plan(problem, 0))
                self._fields.pop(env, None)
            else:
                self._fields[env] = space_time_field(problem, self.field_resolution, self.field_margin,
                                                     self.wall_margin)
                self._paths.pop(env, None)

    def _plan(self, problem: Any, t0: int) -> np.ndarray:
        """The certified path from the robot's state at step ``t0`` (see `certified_path`)."""
        path, _ = certified_path(problem, t0, resolution=self.resolution, refine=self.refine)
        return path

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        out = np.zeros(state.pos.shape)
        for e, i in np.argwhere(mask):
            if i != ROBOT:
                raise ValueError("the oracle controller drives the robot only")
            out[e, i] = self._action(state, int(e))
        return out

    def _action(self, state: WorldState, e: int) -> np.ndarray:
        if e in self._fields:
            return self._steer(state, e)
        t = int(state.step_count[e])
        pos = state.pos[e, ROBOT]
        t0, path = self._paths[e]
        k = t - t0
        if k < len(path) and np.hypot(*(pos - path[k])) > self.replan_distance and t - self._last_plan[e] >= self.replan_every:
            problem = replace(self._problems[e], start=pos.copy())
            path, _ = certified_path(problem, t, resolution=self.resolution, refine=self.refine)
            self._paths[e] = (t, path)
            self._last_plan[e] = t
            self.replans += 1
            t0, k = t, 0
        target = path[min(k + 1, len(path) - 1)]
        d = target - pos
        dist = float(np.hypot(d[0], d[1]))
        dt = float(state.dt[e])
        if dist <= 0.0:
            return np.zeros(2)
        limit = float(state.max_turn[e, ROBOT])
        turn = float(np.clip(wrap_angle(np.arctan2(d[1], d[0]) - state.heading[e, ROBOT]), -limit, limit))
        heading = state.heading[e, ROBOT] + turn
        along = d[0] * np.cos(heading) + d[1] * np.sin(heading)
        speed = min(max(along, 0.0), dist) / dt
        return np.array([min(speed, float(state.v_max[e, ROBOT])), turn])

    def _steer(self, state: WorldState, e: int) -> np.ndarray:
        problem = self._problems[e]
        field, grid, static = self._fields[e]
        t = int(state.step_count[e])
        horizon = 2 + self.hold
        fut = problem.future.positions
        idx = np.minimum(np.arange(t, t + horizon + 1), len(fut) - 1)
        speed, turn, _ = steer(
            float(state.pos[e, ROBOT, 0]), float(state.pos[e, ROBOT, 1]), float(state.heading[e, ROBOT]),
            float(state.v_max[e, ROBOT]), float(state.max_turn[e, ROBOT]), problem.radius, problem.dt,
            SPEEDS, TURNS, self.hold, np.ascontiguousarray(fut[idx]), problem.future.radius,
            np.full(horizon + 1, self.ped_margin),
            problem.walls, self.wall_margin, float(problem.goal[0]), float(problem.goal[1]), problem.tolerance,
            field, t, static, grid.x0, grid.y0, grid.h, 1.0, self.commit,
        )
        return np.array([speed, turn])


SPEEDS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
"""Candidate speeds of the steering, as fractions of the top speed."""
TURNS = np.linspace(-1.0, 1.0, 7)
"""Candidate heading changes of the steering, as fractions of the turn limit."""
LATE = 1000
"""Time to go added past the time limit: any arrival in time beats every late one, and among late ones
the nearer (walls alone) is better."""


def space_time_field(problem: Any, resolution: float, margin: float, wall_margin: float,
                     t0: int = 0, steps: int | None = None, terminal: np.ndarray | None = None):
    """The time-to-go field [S + 1, H, W] (int16; `reach.UNREACHABLE` where the goal is out of reach) of
    the problem from step ``t0`` over ``steps`` steps (default: to the time limit), its grid, and the
    walls-only time to go [H, W]: cells keep ``wall_margin`` from the walls and ``margin`` from every
    pedestrian's disc."""
    grid = make_grid(problem, resolution, t0)
    d_wall = wall_distance(problem, grid)
    free = d_wall >= problem.radius + wall_margin
    xs, ys = grid.centres()
    goal_cells = np.hypot(xs[None, :] - problem.goal[0], ys[:, None] - problem.goal[1]) <= problem.tolerance
    fut = problem.future
    last = problem.max_steps if steps is None else min(problem.max_steps, t0 + steps)
    ped = np.ascontiguousarray(fut.positions[t0 : last + 1])
    offsets = move_offsets(move_widths(resolution, problem.step_len, relaxed=False))
    static = np.empty(grid.shape, np.int16)
    static_time_to_go(free, goal_cells, offsets, static)
    if terminal is None:  # after the time limit: the walls-only distance, after every reachable arrival
        late = LATE + len(ped) - 1
        terminal = np.where(static < UNREACHABLE, np.minimum(static.astype(np.int32) + late, 32000), UNREACHABLE)
        terminal = terminal.astype(np.int16)
    out = np.empty((len(ped), *grid.shape), np.int16)
    thresh = np.ascontiguousarray(np.broadcast_to(problem.radius + fut.radius + margin, (len(ped), len(fut.radius))))
    time_to_go(free, goal_cells, ped, thresh, grid.x0, grid.y0, resolution, offsets, terminal, out,
               float(problem.start[0]), float(problem.start[1]), problem.step_len)
    return out, grid, static
