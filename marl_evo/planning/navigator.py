"""The hierarchical navigator: global plan -> gap waypoint -> any controller driving to the waypoint.

`WaypointNavigator` wraps a controller (a scripted one, a learned policy's `PolicyController`, the
sampling MPC) and drives the agents it is given. Each step, for each driven agent, it

1. takes the global plan goal from its `GlobalPlanner` (the map is rebuilt from the environment's
   walls; the agent's own goal is the end of the plan): the farthest point of the plan's local segment
   (within the lookahead) that is in sight on the scan, else the farthest point of that segment;
2. scans the walls around the agent (the simulation's lidar with the same beams and range as the
   observation, other agents left out: the waypoint planner gives a coarse route, the wrapped
   controller avoids the crowd); a plan goal in straight sight is the waypoint, and for one out of
   sight the gap planner picks the gap waypoint (its own sight test inflates the agent's disc more, and
   answering it for a goal already in sight led agents at narrow doorways back into the room);
3. hands the wrapped controller a view of the world state in which the agent's goal is the waypoint,
   builds the wrapped controller's own observation kind from that view, and returns its actions.

Agents that stand still (`StandingTracker`: not moved for a second) are temporary obstacles
(``avoid_standing``): the global plan goes around their discs (replanned when they move off or a new
one blocks it), and a wrapped controller that takes them (the MPC's ``standing``) is told which they
are and keeps its real goal, planning around them on its own navigation field (the gap waypoint,
planned on the walls, would lead it into local minima in front of them).

Option: ``wall_guard`` shortens any step of the wrapped controller that would run the agent's disc into a
wall of the same walls-only scan (`marl_evo.planning.wall_guard`; the spec ``wp+guard+SPEC``), and
``crowd_guard`` replaces an action predicted to run into another agent within 1.6 s by the nearest one
that is not (`marl_evo.planning.crowd_guard`; ``wp+crowd+SPEC``). Both are safety layers around the
wrapped controller, off by default; the crowd guard runs first, the wall guard has the last word.

Option: GA3C-CADRL sees only agents, so ``walls_as_neighbours`` adds the nearest wall points of the
scan to its observation as standing discs (one per sector around the agent).

Nothing else changes: the simulation still scores and ends episodes on the agents' real goals, and the
wrapped controller never knows that its goal is a waypoint. A controller that accepts a ``cost_to_go``
(the sampling MPC) also gets the global plan, as a navigation function (`PlanCost`) that replaces its
own navigation field.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import numpy as np

from marl_evo.controllers.base import Controller
from marl_evo.planning.crowd_guard import CROWD_HORIZON, guard_crowd
from marl_evo.planning.gap_planner import farthest_reachable, gap_waypoints
from marl_evo.planning.global_planner import GlobalPlanner
from marl_evo.planning.predictive import CrowdMemory
from marl_evo.planning.standing import StandingTracker
from marl_evo.planning.wall_guard import guard_speeds
from marl_evo.sensors.ga3c import ga3c_observation
from marl_evo.sensors.observation import observe, to_frame
from marl_evo.world.geometry import lidar_scan
from marl_evo.world.state import WorldState

__all__ = ["PlanCost", "WaypointNavigator"]

SIGHT_INFLATION = 1.05
"""A plan point is in sight when a disc of this x the agent's radius runs straight to it on the scan (the
plan itself keeps radius + margin from the walls)."""
WALL_BLIND_MARGIN = 0.4
"""A wrapped controller that sees no walls (GA3C-CADRL observations) gets plans keeping this margin [m]
over its radius from the walls where they can (0.1 m for the others) ..."""
WALL_BLIND_SIGHT = 1.5
"""... and plan points in sight of a disc this x its radius (it cuts straight at its waypoint, corners
included). Chosen on rooms4_slow_walkers seeds 1000-1199 (docs/navigation.md): 69% -> 84.5%."""
WALL_SECTORS = 12
"""Walls as neighbours: one standing disc per sector of this many equal sectors around the agent..."""
WALL_DISC = 0.2
"""... of this radius [m], its surface on the sector's nearest scan hit ..."""
WALL_REACH = 2.5
"""... when that hit is within this range [m]."""


class WaypointNavigator(Controller):
    """Drives the masked agents with ``inner`` aimed at gap waypoints along global plans.

    Args:
        inner: the wrapped controller (it reads the waypoint as its goal).
        lidar_beams, lidar_range, max_neighbours: the sensors of the simulation (the config's), for the
            waypoint planner's scan and the wrapped controller's observation.
        planner: the global planner (default: `GlobalPlanner()`, with margin `WALL_BLIND_MARGIN` for a
            wrapped controller reading GA3C-CADRL observations, which hold no walls).
        gap_options: keyword arguments of `marl_evo.planning.gap_planner.find_gaps`.
        walls_as_neighbours: a wrapped controller reading GA3C-CADRL observations (which hold no walls)
            also sees the nearest walls of its scan as standing discs (see `_ga3c_with_walls`).
        avoid_standing: plan around agents that stand still (default); False: plans see the walls alone.
        standing: the tracker that says which agents stand still (default: `StandingTracker()`).
        sight_inflation: a plan point is in sight when a disc of this x the agent's radius runs straight
            to it on the scan (default `SIGHT_INFLATION`; `WALL_BLIND_SIGHT` for GA3C-CADRL observations).
        wall_guard: cut the wrapped controller's speed where its step would bring the disc within a margin
            of a wall point of the walls-only scan (`marl_evo.planning.wall_guard`); off by default.
        crowd_guard: replace the wrapped controller's action where it is predicted (on the `predictive`
            planner's memory of the crowd) to run into another agent (`marl_evo.planning.crowd_guard`);
            off by default.
    """

    observation = None

    def __init__(
        self,
        inner: Controller,
        *,
        lidar_beams: int = 360,
        lidar_range: float = 6.0,
        max_neighbours: int = 10,
        planner: GlobalPlanner | None = None,
        gap_options: dict[str, Any] | None = None,
        walls_as_neighbours: bool = False,
        avoid_standing: bool = True,
        standing: StandingTracker | None = None,
        sight_inflation: float | None = None,
        wall_guard: bool = False,
        crowd_guard: bool = False,
    ) -> None:
        if not isinstance(inner, Controller):
            raise TypeError(f"WaypointNavigator wraps a Controller, got {type(inner).__name__}")
        if isinstance(inner, WaypointNavigator):
            raise TypeError("WaypointNavigator cannot wrap another WaypointNavigator")
        self.inner = inner
        self.lidar_beams = int(lidar_beams)
        self.lidar_range = float(lidar_range)
        self.max_neighbours = int(max_neighbours)
        blind = inner.observation == "ga3c"  # sees agents only
        self.planner = planner if planner is not None else GlobalPlanner(margin=WALL_BLIND_MARGIN if blind else 0.1)
        self.gap_options = dict(gap_options or {})
        self.min_advance = float(self.gap_options.get("min_advance", 0.3))
        self.walls_as_neighbours = bool(walls_as_neighbours)
        self.avoid_standing = bool(avoid_standing)
        if sight_inflation is None:
            sight_inflation = WALL_BLIND_SIGHT if blind else SIGHT_INFLATION
        self.sight_inflation = float(sight_inflation)
        self.standing = standing if standing is not None else StandingTracker()
        self.wall_guard = bool(wall_guard)
        self.crowd_guard = bool(crowd_guard)
        self.crowd_memory = CrowdMemory() if self.crowd_guard else None
        self._ranges: np.ndarray | None = None
        params = inspect.signature(inner.act).parameters
        self._takes_plan = "cost_to_go" in params
        self._takes_standing = "standing" in params
        self._standing: np.ndarray | None = None
        self.waypoints: np.ndarray | None = None
        """[E, N, 2] the last waypoint of every agent driven so far (NaN where none): for drawing."""
        self.plan_goals: np.ndarray | None = None
        """[E, N, 2] the last global plan goals, likewise."""

    @property
    def reads_tracks(self) -> bool:
        return self.inner.reads_tracks

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        self._clear(state, envs)
        self.inner.reset(state, envs)

    def load_episodes(self, state: WorldState, envs: np.ndarray, scenarios: Any) -> None:
        self._clear(state, envs)
        self.inner.load_episodes(state, envs, scenarios)

    def _clear(self, state: WorldState, envs: np.ndarray) -> None:
        if self.crowd_memory is not None:
            self.crowd_memory.reset(state, envs)
        self.planner.reset(envs)
        self.standing.reset(envs)
        if self.waypoints is not None and self.waypoints.shape[:2] == state.pos.shape[:2]:
            self.waypoints[envs] = np.nan
            self.plan_goals[envs] = np.nan

    def state_dict(self) -> dict[str, Any]:
        """The plans, the standing tracker and the last waypoints as plain data (exact resume; the wrapped
        controller's own state is not included; the crowd guard's memory is, where the guard is on)."""
        none = np.zeros((0, 0, 2))
        out = {
            "planner": self.planner.state_dict(),
            "standing": self.standing.state_dict(),
            "waypoints": none if self.waypoints is None else self.waypoints.copy(),
            "plan_goals": none if self.plan_goals is None else self.plan_goals.copy(),
        }
        if self.crowd_memory is not None:
            out["crowd"] = self.crowd_memory.state_dict()
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore `state_dict`; a ValueError names what does not fit."""
        keys = {"planner", "standing", "waypoints", "plan_goals"} | ({"crowd"} if self.crowd_memory is not None else set())
        if not isinstance(state, dict) or set(state) != keys:
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"navigator state has keys {got}; expected {sorted(keys)}")
        waypoints, plan_goals = (np.asarray(state[k], np.float64) for k in ("waypoints", "plan_goals"))
        if waypoints.shape != plan_goals.shape or waypoints.ndim != 3 or waypoints.shape[2] != 2:
            raise ValueError(f"navigator state: waypoints {waypoints.shape} and plan_goals {plan_goals.shape} "
                             "must both be [E, N, 2]")
        self.planner.load_state_dict(state["planner"])
        self.standing.load_state_dict(state["standing"])
        if self.crowd_memory is not None:
            self.crowd_memory.load_state_dict(state["crowd"])
        self.waypoints = None if waypoints.size == 0 else waypoints.copy()
        self.plan_goals = None if plan_goals.size == 0 else plan_goals.copy()

    def _remember(self, state: WorldState, mask: np.ndarray, waypoints: np.ndarray, plan_goals: np.ndarray) -> None:
        if self.waypoints is None or self.waypoints.shape[:2] != state.pos.shape[:2]:
            self.waypoints = np.full(state.pos.shape, np.nan)
            self.plan_goals = np.full(state.pos.shape, np.nan)
        self.waypoints[mask] = waypoints
        self.plan_goals[mask] = plan_goals

    def waypoint_goals(self, state: WorldState, mask: np.ndarray) -> np.ndarray:
        """The waypoints [M, 2] (world frame) of the agents in ``mask`` (``np.nonzero`` order)."""
        return self._waypoints(state, mask)[0]

    def _waypoints(self, state: WorldState, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(waypoints [M, 2], the walls-only scans [M, B] they were planned on)."""
        e_idx, n_idx = np.nonzero(mask)
        standing = self.standing.update(state) & ~mask if self.avoid_standing else None
        self._standing = standing
        plan_goals = self.planner.update(state, mask, standing)
        pos = state.pos[e_idx, n_idx]
        heading = state.heading[e_idx, n_idx]
        ranges = self._walls_scan(state, mask)
        radius = state.radius[e_idx, n_idx]
        local, seen = self._in_sight(e_idx, n_idx, pos, heading, ranges, radius, to_frame(plan_goals - pos, heading))
        wp_local = local.copy()
        if not seen.all():  # a plan goal in straight sight is the waypoint; the gaps lead to the others
            wp_local[~seen] = gap_waypoints(ranges[~seen], local[~seen], radius[~seen], self.lidar_range,
                                            **self.gap_options)[0]
        waypoints = pos + to_frame(wp_local, -heading)
        self._remember(state, mask, waypoints, plan_goals)
        return waypoints, ranges

    def _walls_scan(self, state: WorldState, mask: np.ndarray) -> np.ndarray:
        """The walls-only scans [M, B] of the masked agents (other agents left out)."""
        e_idx, n_idx = np.nonzero(mask)
        no_discs = np.zeros(state.present.shape, bool)
        return lidar_scan(
            state.pos, state.heading, mask, state.walls, state.n_walls, state.pos, state.radius, no_discs,
            self.lidar_beams, self.lidar_range,
        )[e_idx, n_idx]

    def _ga3c_with_walls(self, view: WorldState, mask: np.ndarray, ranges: np.ndarray) -> np.ndarray:
        """GA3C-CADRL observations [M, 138] in which the walls of the scans ``ranges`` [M, B] also appear,
        as standing discs: in each of `WALL_SECTORS` equal sectors around the agent, a disc of `WALL_DISC`
        radius whose surface touches the sector's nearest scan hit, if that is within `WALL_REACH`."""
        e_idx, n_idx = np.nonzero(mask)
        m, n = len(e_idx), view.num_agents
        b = ranges.shape[1]
        sectors = WALL_SECTORS
        per = b // sectors
        r = ranges[:, : per * sectors].reshape(m, sectors, per)
        k = np.argmin(r, axis=2)
        dist = np.take_along_axis(r, k[..., None], axis=2)[..., 0]
        beam = np.arange(sectors)[None, :] * per + k
        angle = view.heading[e_idx, n_idx][:, None] + 2.0 * np.pi * beam / b
        centre = view.pos[e_idx, n_idx][:, None, :] + (dist + WALL_DISC)[..., None] * np.stack(
            [np.cos(angle), np.sin(angle)], axis=-1
        )
        seen = dist <= WALL_REACH
        pos = np.concatenate([view.pos[e_idx], centre], axis=1)
        vel = np.concatenate([view.vel[e_idx], np.zeros((m, sectors, 2))], axis=1)
        heading = np.concatenate([view.heading[e_idx], np.zeros((m, sectors))], axis=1)
        radius = np.concatenate([view.radius[e_idx], np.full((m, sectors), WALL_DISC)], axis=1)
        v_max = np.concatenate([view.v_max[e_idx], np.zeros((m, sectors))], axis=1)
        goal = np.concatenate([view.goal[e_idx], centre], axis=1)
        present = np.concatenate([view.present[e_idx], seen], axis=1)
        observers = np.zeros((m, n + sectors), bool)
        observers[np.arange(m), n_idx] = True
        full = ga3c_observation(pos, vel, heading, radius, v_max, goal, present, observers)
        return full[observers]

    def _in_sight(self, e_idx, n_idx, pos, heading, ranges, radius, plan_goal_local) -> tuple[np.ndarray, np.ndarray]:
        """(plan goals [M, 2] in the agent frame, in sight [M]): the global plan goal of each agent as the
        paper's planner takes it: the farthest point of the plan's local segment (the plan ahead until it
        first leaves the lookahead) that the agent can run to in a straight line (a disc of
        ``sight_inflation`` x its radius); the farthest point of the segment where none is in sight."""
        points, _ = self.planner.ahead(e_idx, n_idx, 2.0 * self.planner.lookahead, every=2)
        local = to_frame(points - pos[:, None, :], heading[:, None])
        dist = np.hypot(local[..., 0], local[..., 1])
        segment = np.cumprod(dist <= self.planner.lookahead, axis=1).astype(bool)
        # plan points keep radius + margin from the walls: a straight run to one needs only a little
        # more than the radius; points underfoot would stall the wrapped controller
        last = farthest_reachable(ranges, local, segment & (dist >= self.min_advance), radius, self.lidar_range,
                                  self.sight_inflation)
        pick = local[np.arange(len(local)), last]
        return np.where((last >= 0)[:, None], pick, plan_goal_local), last >= 0

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        if not mask.any():
            return np.zeros(state.pos.shape)
        view, inner_obs, extra = self.inner_inputs(state, mask)
        actions = self.inner.act(view, mask, inner_obs, **extra)
        return self.guarded(state, mask, actions) if self.wall_guard or self.crowd_guard else actions

    def guarded(self, state: WorldState, mask: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``actions`` [E, N, 2] with the masked agents' actions through the crowd guard and their speeds cut
        by the wall guard on the walls-only scans of this step's `inner_inputs` (speed and turn first
        clipped to the agents' limits, as the dynamics clip them); call it after `inner_inputs` (or
        `inner_observation`) on the same state."""
        e_idx, n_idx = np.nonzero(mask)
        out = np.array(actions, dtype=np.float64, copy=True)
        speed = np.clip(out[e_idx, n_idx, 0], 0.0, state.v_max[e_idx, n_idx])
        turn = np.clip(out[e_idx, n_idx, 1], -state.max_turn[e_idx, n_idx], state.max_turn[e_idx, n_idx])
        if self.crowd_guard:
            near = self.crowd_memory.observe(state, e_idx, n_idx)
            pred = self.crowd_memory.predict(state, e_idx, near, CROWD_HORIZON)
            speed, turn = guard_crowd(state, e_idx, n_idx, speed, turn, pred=pred)
        if self.wall_guard:
            ranges = self._ranges if self._ranges is not None and len(self._ranges) == len(e_idx) else None
            if ranges is None:  # e.g. restored from a state: the scan is the same function of the state
                ranges = self._walls_scan(state, mask)
            speed = guard_speeds(ranges, speed, turn, state.radius[e_idx, n_idx], state.dt[e_idx],
                                 self.lidar_range)
        out[e_idx, n_idx, 0] = speed
        out[e_idx, n_idx, 1] = turn
        return out

    def inner_observation(self, state: WorldState, mask: np.ndarray) -> np.ndarray | None:
        """The wrapped controller's observations [M, D] of the agents in ``mask`` (their goals the
        waypoints), exactly as `act` hands them over; it advances the plans and the standing tracker
        as `act` does (call once per step). Training shows a policy its goal this way
        (`marl_evo.vec_env.CrowdVecEnv`, ``goal = "waypoint"``)."""
        return self.inner_inputs(state, mask)[1]

    def inner_inputs(self, state: WorldState, mask: np.ndarray) -> tuple[WorldState, np.ndarray | None, dict[str, Any]]:
        """(the world as the wrapped controller sees it, its observations of the masked agents or None,
        the extra keyword arguments of its ``act``) for this step."""
        waypoints, ranges = self._waypoints(state, mask)
        self._ranges = ranges
        goal = state.goal.copy()
        goal[mask] = waypoints
        if self._takes_standing and self._standing is not None:
            # a controller that takes the standing agents (the MPC) plans around them on its own field
            # to the real goal: keep that goal, so the field is made once per standing set
            among = mask & self._standing.any(axis=1, keepdims=True)
            goal[among] = state.goal[among]
        view = dataclasses.replace(state, goal=goal)
        kind = self.inner.observation
        if kind == "ga3c" and self.walls_as_neighbours:
            inner_obs = self._ga3c_with_walls(view, mask, ranges)
        elif kind:
            inner_obs = observe(view, mask, kind, self.lidar_beams, self.lidar_range, self.max_neighbours)
        else:
            inner_obs = None
        extra: dict[str, Any] = {}
        if self._takes_plan:
            extra["cost_to_go"] = self.plan_cost(mask, waypoints)
        if self._takes_standing and self._standing is not None:
            extra["standing"] = self._standing
        return view, inner_obs, extra

    def plan_cost(self, mask: np.ndarray, waypoints: np.ndarray) -> PlanCost:
        """The cost-to-go of the masked agents' global plans (see `PlanCost`)."""
        e_idx, n_idx = np.nonzero(mask)
        points, to_go = self.planner.ahead(e_idx, n_idx, 2.0 * self.planner.lookahead)
        # the waypoint stands in for the plan goal: same plan length to go from there
        plan_goal = self.plan_goals[mask]
        d = np.hypot(points[..., 0] - plan_goal[:, 0:1], points[..., 1] - plan_goal[:, 1:2])
        at_goal = to_go[np.arange(len(d)), np.argmin(np.where(np.isfinite(d), d, np.inf), axis=1)]
        points = np.concatenate([points, waypoints[:, None, :]], axis=1)
        to_go = np.concatenate([to_go, at_goal[:, None]], axis=1)
        return PlanCost(points, to_go)


class PlanCost:
    """A navigation function from a global plan: the cost-to-go of a point p is the least, over the plan
    points q ahead of the agent (and its waypoint), of |p - q| + the plan length from q to the goal."""

    def __init__(self, points: np.ndarray, to_go: np.ndarray) -> None:
        self.points = points  # [M, K, 2], NaN padding
        self.to_go = to_go  # [M, K], inf padding

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Cost-to-go [M, ...] of points [M, ..., 2]."""
        extra = (1,) * (points.ndim - 2)
        qx = self.points[..., 0].reshape(len(self.points), *extra, -1)
        qy = self.points[..., 1].reshape(len(self.points), *extra, -1)
        go = self.to_go.reshape(len(self.points), *extra, -1)
        d = np.hypot(points[..., 0, None] - qx, points[..., 1, None] - qy)
        return np.where(np.isfinite(go), d + go, np.inf).min(axis=-1)
