"""The global planner of the hierarchical navigator: shortest paths on the known map, and the plan goal.

A plan is `Map.shortest_path` on the map's grid inflated by the agent's radius plus ``margin`` (8-connected
Dijkstra, string-pulled with exact segment checks: the map module's own planner), then tightened
(`tighten`: the string pulled again over points between the grid vertices). Controllers see only
the world state, so the map is rebuilt from an environment's wall segments (the boundary of its free
space: `map_from_walls`, cached by the walls' bytes, so a map pool is rasterised once per map).

`GlobalPlanner` keeps one plan per driven agent, resampled every ``spacing`` metres, and tracks each
agent's progress along it, batched over the agents it is asked about. It replans when an episode or a
goal changes and when the agent strays more than ``corridor`` metres from its plan. The "global plan
goal" of an agent is the farthest point of its plan ahead of it that is still within ``lookahead``
metres (straight distance) of it; the local planner turns it into a waypoint.

Standing agents (``update(..., standing=...)``) are temporary obstacles: a plan keeps its agent's disc
off the discs of the standing agents within ``sense_range`` (the map's free space less those discs), and
is made again when a standing agent it did not avoid comes to block it, or one it avoided moves off.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import shapely

from marl_evo.maps.base import Map
from marl_evo.maps.paths import pull_string
from marl_evo.world.state import WorldState

__all__ = ["GlobalPlanner", "map_from_walls", "plan_margins", "plan_path", "plans_ahead", "polyline_length", "prime",
           "resample", "robot_plans_ahead", "tighten"]

_MAP_CACHE_SIZE = 64
_maps: OrderedDict[bytes, Map | None] = OrderedDict()
_PATH_CACHE_SIZE = 256
_paths: OrderedDict[tuple, tuple[Map | None, np.ndarray | None]] = OrderedDict()


def map_from_walls(walls: np.ndarray) -> Map | None:
    """The `Map` whose free space the wall segments [K, 4] bound (even-odd: rooms with obstacles as
    holes); None without walls (an open plane: every straight path is free). Cached per wall set."""
    walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
    if len(walls) == 0:
        return None
    key = walls.tobytes()
    if key in _maps:
        _maps.move_to_end(key)
        return _maps[key]
    area = shapely.build_area(shapely.multilinestrings(walls.reshape(-1, 2, 2)))
    world = Map(area, "walls") if area.area > 0.0 and area.geom_type in ("Polygon", "MultiPolygon") else None
    _maps[key] = world
    if len(_maps) > _MAP_CACHE_SIZE:
        _maps.popitem(last=False)
    return world


def polyline_length(path: np.ndarray) -> float:
    """Length [m] of a polyline [P, 2]."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points [Q, 2] every ``spacing`` metres along a polyline [P, 2], both ends included."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if total <= 0.0:
        return path[:1].copy()
    s = np.append(np.arange(0.0, total, spacing), total)
    return np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], axis=1)


def _nearest_free_point(world: Map, point: np.ndarray, clearance: float) -> np.ndarray | None:
    """The centre of the grid cell free with ``clearance`` nearest to ``point`` (None if there is none)."""
    mask = world.clearance_mask(clearance)
    cells = np.argwhere(mask)
    if len(cells) == 0:
        return None
    centres = world.cell_centres(cells)
    return centres[int(np.argmin(np.hypot(centres[:, 0] - point[0], centres[:, 1] - point[1])))]


def plan_path(world: Map | None, start: np.ndarray, goal: np.ndarray, clearance: float) -> np.ndarray | None:
    """A short path [P, 2] from ``start`` to ``goal`` keeping ``clearance`` from the walls of ``world``.

    Without a map the path is the straight segment. An end that is itself too close to a wall (an agent
    pressed against one) is first joined straight to the nearest grid cell free with the clearance.
    None when the two are not connected for that clearance.
    """
    start = np.asarray(start, dtype=np.float64).reshape(2)
    goal = np.asarray(goal, dtype=np.float64).reshape(2)
    if world is None:
        return np.stack([start, goal])
    ends = np.stack([start, goal])
    free = world.is_free(ends, clearance)
    a = start if free[0] else _nearest_free_point(world, start, clearance)
    b = goal if free[1] else _nearest_free_point(world, goal, clearance)
    if a is None or b is None:
        return None
    path = world.shortest_path(a, b, clearance)
    if path is None:
        return None
    path = tighten(world, path, clearance)
    if not free[0]:
        path = np.concatenate([start[None], path])
    if not free[1]:
        path = np.concatenate([path, goal[None]])
    return path


def _path_key(world: Map | None, start: np.ndarray, goal: np.ndarray, clearance: float) -> tuple:
    """The key of a plan in `cached_plan_path`'s memory (also `prime`'s)."""
    start = np.asarray(start, dtype=np.float64).reshape(2)
    goal = np.asarray(goal, dtype=np.float64).reshape(2)
    return id(world), start.tobytes(), goal.tobytes(), float(clearance)


def _remember_path(key: tuple, world: Map | None, path: np.ndarray | None) -> None:
    """Keep a plan (a copy) under ``key``, the newest; the oldest beyond the memory's size go."""
    _paths[key] = (world, None if path is None else path.copy())  # the map held: its id stays unique
    _paths.move_to_end(key)
    while len(_paths) > _PATH_CACHE_SIZE:
        _paths.popitem(last=False)


def cached_plan_path(world: Map | None, start: np.ndarray, goal: np.ndarray, clearance: float) -> np.ndarray | None:
    """`plan_path`, remembered per (map, start, goal, clearance): the runs of a suite cell that start
    every episode from the same pose on the same map (a 120 m path takes seconds to tighten) plan once."""
    start = np.asarray(start, dtype=np.float64).reshape(2)
    goal = np.asarray(goal, dtype=np.float64).reshape(2)
    key = _path_key(world, start, goal, clearance)
    hit = _paths.get(key)
    if hit is not None and hit[0] is world:
        _paths.move_to_end(key)
        return None if hit[1] is None else hit[1].copy()
    path = plan_path(world, start, goal, clearance)
    _remember_path(key, world, path)
    return path


def plan_margins(margin: float) -> list[float]:
    """The clearances over the agent's radius a plan tries in turn, widest first: ``margin``, at most
    0.1 m (every generated map is connected for the robot's radius + 0.1 m), then none."""
    return sorted({float(margin), min(float(margin), 0.1), 0.0}, reverse=True)


def plans_ahead(walls: np.ndarray, start: np.ndarray, goal: np.ndarray, radius: float,
                margin: float) -> list[tuple[float, np.ndarray | None]]:
    """The (clearance, path or None) pairs an agent's first plan of an episode computes on the map of
    ``walls`` when it has no standing agents to go around (`GlobalPlanner` tries `plan_margins` in turn
    until one gives a path): made where the episode is drawn ahead, handed to the planner by `prime`."""
    world = map_from_walls(walls)
    out: list[tuple[float, np.ndarray | None]] = []
    for m in plan_margins(margin):
        clearance = float(radius) + m
        path = plan_path(world, start, goal, clearance)
        out.append((clearance, path))
        if path is not None:
            break
    return out


def robot_plans_ahead(scenario, margin: float) -> list[tuple[float, np.ndarray | None]]:
    """`plans_ahead` for a scenario's robot (agent 0) on the scenario's map (a prefetcher's ``prepare``)."""
    robot = scenario.agents[0]
    return plans_ahead(scenario.map.walls, robot.position, robot.goal, robot.radius, margin)


def prime(walls: np.ndarray, start: np.ndarray, goal: np.ndarray, plans: list[tuple[float, np.ndarray | None]]) -> None:
    """Put plans made elsewhere (`plans_ahead`, in a worker) into `cached_plan_path`'s memory, as if
    they had been made here: the planner then takes them instead of planning (the same paths, since a
    plan is a pure function of the map, the ends and the clearance)."""
    world = map_from_walls(walls)
    for clearance, path in plans:
        _remember_path(_path_key(world, start, goal, clearance), world, path)


def tighten(world: Map, path: np.ndarray, clearance: float, spacing: float = 0.05, passes: int = 2) -> np.ndarray:
    """A shorter path with the same ends: ``passes`` times, resample every ``spacing`` metres and pull
    the string (from each kept point, jump to the farthest point in free sight with the clearance).

    `Map.shortest_path` pulls the string over its grid cells' centres, which a conservative grid keeps
    up to a cell away from a corner; points between them let the path hug the corner within a cell.
    """
    for _ in range(passes):
        path = pull_string(world, resample(path, spacing), clearance)
    return path


@dataclass
class _Plan:
    key: int  # the episode's key
    goal: tuple[float, float]
    points: np.ndarray  # [Q, 2] resampled plan (just the goal when there is no path)
    progress: int  # index of the plan point nearest the agent so far
    found: bool  # a path exists (False: the plan is the goal alone)
    avoid: np.ndarray  # [k] the standing agents the plan goes around


class GlobalPlanner:
    """Plans of many agents on their environments' maps, with progress tracking and plan goals.

    Args:
        margin: extra clearance [m] over the agent's radius that the plan keeps from walls where it can;
            where no path keeps it, 0.1 m (every generated map is connected for the robot's radius +
            0.1 m), then none.
        lookahead: the plan goal is the farthest plan point within this straight distance [m].
        corridor: replan when the agent is farther than this [m] from its plan.
        spacing: distance [m] between resampled plan points.
        window: how far ahead [m] along the plan the agent's nearest point is searched for each step.
        sense_range: standing agents within this distance [m] of the agent are planned around.
    """

    def __init__(
        self, margin: float = 0.1, lookahead: float = 3.0, corridor: float = 1.0, spacing: float = 0.1,
        window: float = 3.0, sense_range: float = 6.0,
    ) -> None:
        for name, value in (("margin", margin), ("lookahead", lookahead), ("corridor", corridor),
                            ("spacing", spacing), ("window", window), ("sense_range", sense_range)):
            if not (math.isfinite(value) and value >= 0.0) or (name != "margin" and value <= 0.0):
                raise ValueError(f"GlobalPlanner {name} = {value!r}: expected a positive number")
        self.margin = float(margin)
        self.lookahead = float(lookahead)
        self.corridor = float(corridor)
        self.spacing = float(spacing)
        self.window = max(1, round(window / spacing))
        self.sense_range = float(sense_range)
        self.plans: dict[tuple[int, int], _Plan] = {}
        self.replans = 0

    def reset(self, envs: np.ndarray) -> None:
        """Forget the plans of environments ``envs`` (new episodes)."""
        gone = {int(e) for e in np.asarray(envs).ravel()}
        for key in [k for k in self.plans if k[0] in gone]:
            del self.plans[key]

    def _plan(self, state: WorldState, e: int, n: int, standing: np.ndarray | None = None) -> _Plan:
        world = map_from_walls(state.walls[e, : state.n_walls[e]])
        goal = state.goal[e, n]
        avoid = self._sensed(state, e, n, standing)
        worlds = [world]
        if len(avoid):
            worlds.insert(0, _with_discs(world, state.pos[e, avoid], state.radius[e, avoid]))
        path = None
        for w in worlds:
            planner = cached_plan_path if w is world else plan_path
            for margin in plan_margins(self.margin):
                path = planner(w, state.pos[e, n], goal, float(state.radius[e, n]) + margin)
                if path is not None:
                    break
            if path is not None:
                break
            avoid = avoid[:0]
        found = path is not None
        points = resample(path, self.spacing) if found else goal[None].copy()
        return _Plan(int(state.key[e]), (float(goal[0]), float(goal[1])), points, 0, found, avoid)

    def _sensed(self, state: WorldState, e: int, n: int, standing: np.ndarray | None) -> np.ndarray:
        """The standing agents of environment ``e`` within ``sense_range`` of agent ``n`` (not itself)."""
        if standing is None:
            return np.zeros(0, np.int64)
        near = standing[e].copy()
        near[n] = False
        gap = state.pos[e] - state.pos[e, n]
        near &= np.hypot(gap[:, 0], gap[:, 1]) <= self.sense_range
        return np.flatnonzero(near)

    def _stale(self, state: WorldState, e: int, n: int, plan: _Plan, standing: np.ndarray) -> bool:
        """Whether a plan must be made again for the standing agents: one it went around moves off, or
        one it did not avoid blocks its next ``2 x lookahead`` metres."""
        if len(plan.avoid) and not standing[e, plan.avoid].all():
            return True
        new = np.setdiff1d(self._sensed(state, e, n, standing), plan.avoid, assume_unique=True)
        if len(new) == 0 or not plan.found:
            return False
        ahead = plan.points[plan.progress : plan.progress + round(2.0 * self.lookahead / self.spacing) + 1]
        reach = state.radius[e, new] + state.radius[e, n]
        d = np.hypot(ahead[:, None, 0] - state.pos[e, new, 0], ahead[:, None, 1] - state.pos[e, new, 1])
        return bool((d < reach[None, :]).any())

    def update(self, state: WorldState, mask: np.ndarray, standing: np.ndarray | None = None) -> np.ndarray:
        """The plan goals [M, 2] (world frame) of the agents in ``mask`` [E, N] (``np.nonzero`` order),
        (re)planning where needed; ``standing`` [E, N]: the agents to plan around (None: none)."""
        e_idx, n_idx = np.nonzero(mask)
        m = len(e_idx)
        if m == 0:
            return np.zeros((0, 2))
        plans = []
        # an environment without standing agents cannot make a plan stale unless the plan went around some
        someone_stands = standing.any(axis=1).tolist() if standing is not None else None
        for e, n in zip(e_idx.tolist(), n_idx.tolist()):
            plan = self.plans.get((e, n))
            goal = (float(state.goal[e, n, 0]), float(state.goal[e, n, 1]))
            if plan is None or plan.key != int(state.key[e]) or plan.goal != goal:
                plan = self.plans[(e, n)] = self._plan(state, e, n, standing)
            elif (standing is not None and (someone_stands[e] or len(plan.avoid))
                  and self._stale(state, e, n, plan, standing)):
                plan = self.plans[(e, n)] = self._plan(state, e, n, standing)
                self.replans += 1
            plans.append(plan)
        pos = state.pos[e_idx, n_idx]
        nearest, dist = self._nearest(plans, pos)
        stray = np.flatnonzero(dist > self.corridor)
        for i in stray.tolist():
            e, n = int(e_idx[i]), int(n_idx[i])
            plans[i] = self.plans[(e, n)] = self._plan(state, e, n, standing)
            self.replans += 1
        if len(stray):
            nearest, dist = self._nearest(plans, pos)
        for plan, k in zip(plans, nearest.tolist()):
            plan.progress = k
        return self._goals(plans, pos, nearest)

    def _padded(self, plans: list[_Plan]) -> tuple[np.ndarray, np.ndarray]:
        sizes = np.array([len(p.points) for p in plans])
        pts = np.full((len(plans), int(sizes.max()), 2), np.nan)
        for i, p in enumerate(plans):
            pts[i, : sizes[i]] = p.points
        return pts, sizes

    def _nearest(self, plans: list[_Plan], pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each agent's nearest plan point within the search window ahead of its progress, and the
        distance [M] from the agent to the plan polyline around it."""
        pts, sizes = self._padded(plans)
        progress = np.array([p.progress for p in plans])
        idx = np.arange(pts.shape[1])[None, :]
        d = np.hypot(pts[..., 0] - pos[:, 0:1], pts[..., 1] - pos[:, 1:2])
        ahead = (idx >= progress[:, None]) & (idx <= progress[:, None] + self.window) & (idx < sizes[:, None])
        nearest = np.argmin(np.where(ahead, d, np.inf), axis=1)
        rows = np.arange(len(plans))
        # distance to the two plan segments at the nearest point (the resampled points alone overstate it)
        lo = np.maximum(nearest - 1, 0)
        hi = np.minimum(nearest + 1, sizes - 1)
        seg_dist = np.minimum(
            _segment_distance(pos, pts[rows, lo], pts[rows, nearest]),
            _segment_distance(pos, pts[rows, nearest], pts[rows, hi]),
        )
        found = np.array([p.found for p in plans])
        return nearest, np.where(found, seg_dist, 0.0)

    def _goals(self, plans: list[_Plan], pos: np.ndarray, nearest: np.ndarray) -> np.ndarray:
        pts, sizes = self._padded(plans)
        idx = np.arange(pts.shape[1])[None, :]
        d = np.hypot(pts[..., 0] - pos[:, 0:1], pts[..., 1] - pos[:, 1:2])
        beyond = (idx > nearest[:, None]) & ((d > self.lookahead) | (idx >= sizes[:, None]))
        first_out = np.where(beyond.any(axis=1), np.argmax(beyond, axis=1), sizes)
        pick = np.maximum(first_out - 1, nearest)
        return pts[np.arange(len(plans)), pick]

    _STATE_KEYS = ("agents", "keys", "goals", "progress", "found", "sizes", "points", "avoid_sizes", "avoid", "replans")

    def state_dict(self) -> dict[str, np.ndarray]:
        """The plans (and their progress) as plain arrays, so that a run can go on exactly after a restore."""
        items = sorted(self.plans.items())
        plans = [p for _, p in items]
        return {
            "agents": np.array([k for k, _ in items], np.int64).reshape(-1, 2),
            "keys": np.array([p.key for p in plans], np.uint64),
            "goals": np.array([p.goal for p in plans], np.float64).reshape(-1, 2),
            "progress": np.array([p.progress for p in plans], np.int64),
            "found": np.array([p.found for p in plans], bool),
            "sizes": np.array([len(p.points) for p in plans], np.int64),
            "points": np.concatenate([p.points for p in plans]) if plans else np.zeros((0, 2)),
            "avoid_sizes": np.array([len(p.avoid) for p in plans], np.int64),
            "avoid": np.concatenate([np.asarray(p.avoid, np.int64) for p in plans]) if plans else np.zeros(0, np.int64),
            "replans": np.array(self.replans, np.int64),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore `state_dict`; a ValueError names what does not fit (nothing changes then)."""
        if not isinstance(state, dict) or set(state) != set(self._STATE_KEYS):
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"planner state has keys {got}; expected {sorted(self._STATE_KEYS)}")
        try:
            agents = np.asarray(state["agents"], np.int64).reshape(-1, 2)
            p = len(agents)
            keys = np.asarray(state["keys"], np.uint64).reshape(p)
            goals = np.asarray(state["goals"], np.float64).reshape(p, 2)
            progress = np.asarray(state["progress"], np.int64).reshape(p)
            found = np.asarray(state["found"], bool).reshape(p)
            sizes = np.asarray(state["sizes"], np.int64).reshape(p)
            points = np.asarray(state["points"], np.float64).reshape(int(sizes.sum()), 2)
            avoid_sizes = np.asarray(state["avoid_sizes"], np.int64).reshape(p)
            avoid = np.asarray(state["avoid"], np.int64).reshape(int(avoid_sizes.sum()))
            replans = int(state["replans"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"planner state: the plan arrays do not fit together: {exc}") from None
        point_ends, avoid_ends = np.cumsum(sizes), np.cumsum(avoid_sizes)
        plans = {}
        for i, (e, n) in enumerate(agents.tolist()):
            plans[(e, n)] = _Plan(
                int(keys[i]), (float(goals[i, 0]), float(goals[i, 1])),
                points[point_ends[i] - sizes[i] : point_ends[i]].copy(), int(progress[i]), bool(found[i]),
                avoid[avoid_ends[i] - avoid_sizes[i] : avoid_ends[i]].copy(),
            )
        self.plans = plans
        self.replans = replans

    def plan_of(self, env: int, agent: int) -> np.ndarray | None:
        """The current resampled plan [Q, 2] of an agent (None if it has none)."""
        plan = self.plans.get((int(env), int(agent)))
        return None if plan is None else plan.points

    def ahead(self, e_idx: np.ndarray, n_idx: np.ndarray, length: float, every: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """(points [M, K, 2], to_go [M, K]): every ``every``-th plan point from each agent's progress point
        up to ``length`` metres of plan ahead (the last plan point always included), and the plan length
        from each to the plan's end; padded with NaN points and inf lengths."""
        reach = round(length / self.spacing)
        rows: list[tuple[_Plan, list[int]] | None] = []
        for e, n in zip(np.asarray(e_idx).tolist(), np.asarray(n_idx).tolist()):
            plan = self.plans.get((e, n))
            if plan is None:
                rows.append(None)
                continue
            last = len(plan.points) - 1
            stop = min(last, plan.progress + reach)
            idx = list(range(plan.progress, stop + 1, every))  # plain lists: a few points, every step
            if not idx:
                idx = [last]
            elif idx[-1] != stop:
                idx.append(stop)
            rows.append((plan, idx))
        k = max([1] + [len(r[1]) for r in rows if r is not None])
        points = np.full((len(rows), k, 2), np.nan)
        to_go = np.full((len(rows), k), np.inf)
        for i, row in enumerate(rows):
            if row is not None:
                plan, idx = row
                at = np.array(idx, np.int64)
                points[i, : len(at)] = plan.points[at]
                to_go[i, : len(at)] = (len(plan.points) - 1 - at) * self.spacing
        return points, to_go


def _with_discs(world: Map | None, centres: np.ndarray, radii: np.ndarray) -> Map | None:
    """``world`` with discs (centres [k, 2], radii [k]) cut out of its free space (the polygons hold the
    whole disc); an open plane (None) stays one: there the wrapped controller goes around on its own."""
    if world is None:
        return None
    outer = np.asarray(radii, dtype=np.float64) / math.cos(math.pi / 16) + 0.005
    discs = shapely.union_all(shapely.buffer(shapely.points(centres), outer, quad_segs=4))
    free = world.free.difference(discs)
    if free.is_empty or free.geom_type not in ("Polygon", "MultiPolygon"):
        return world
    return Map(free, "walls")


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances [M] from points p [M, 2] to segments a [M, 2] -> b [M, 2], row by row."""
    d = b - a
    len2 = (d * d).sum(axis=1)
    t = np.clip(((p - a) * d).sum(axis=1) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
    e = p - a - t[:, None] * d
    return np.hypot(e[:, 0], e[:, 1])
