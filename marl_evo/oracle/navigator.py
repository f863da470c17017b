"""`OracleController`: the robot drives the certified space-time path (privileged: it knows the future).

At the start of each episode it records the pedestrians' future (`marl_evo.oracle.future`) and plans the
certified path of `marl_evo.oracle.ceiling.certified_path`; each step it heads for the path's next
point. A holonomic robot (``robot_max_turn`` = pi) follows the path exactly and so succeeds on exactly
the certified episodes. A robot with a limited turn rate tracks it (turning at most its limit, moving
as far along the wanted step as its new heading allows) and plans again from where it is when it has
drifted more than ``replan_distance`` from the path. With no certified path it drives to the reachable
point nearest the goal and waits there. It is a reference row in tables, and a teacher.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from marl_evo.controllers.base import Controller, wrap_angle
from marl_evo.oracle.ceiling import DEFAULT_REFINE, DEFAULT_RESOLUTION, certified_path, scenario_problem
from marl_evo.oracle.future import record_futures
from marl_evo.world.state import ROBOT, WorldState


class OracleController(Controller):
    """Drives the robot along the certified path of its episode (see the module docstring)."""

    name = "oracle"
    observation = None

    def __init__(self, resolution: float = DEFAULT_RESOLUTION, refine: int = DEFAULT_REFINE,
                 replan_distance: float = 0.1, replan_every: int = 5, margins: tuple[float, ...] = (0.0,)) -> None:
        self.margins = tuple(float(m) for m in margins)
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
            self._paths[env] = (0, self._plan(problem, 0))
            self._last_plan[env] = 0

    def _plan(self, problem: Any, t0: int) -> np.ndarray:
        """The certified path with the largest margin (an inflated disc) that still arrives, else the
        plain one: a robot that cannot follow the path exactly keeps some room for its error."""
        plain = None
        for margin in self.margins:
            inflated = replace(problem, radius=problem.radius + margin) if margin else problem
            path, arrives = certified_path(inflated, t0, resolution=self.resolution, refine=self.refine)
            if arrives:
                return path
            if not margin:
                plain = path
        if plain is None:
            plain, _ = certified_path(problem, t0, resolution=self.resolution, refine=self.refine)
        return plain

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        out = np.zeros(state.pos.shape)
        for e, i in np.argwhere(mask):
            if i != ROBOT:
                raise ValueError("the oracle controller drives the robot only")
            out[e, i] = self._action(state, int(e))
        return out

    def _action(self, state: WorldState, e: int) -> np.ndarray:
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
