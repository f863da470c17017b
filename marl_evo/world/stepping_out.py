"""Pedestrians that step out of walls: hidden against a wall beside the robot's route, they wait, then
walk across the route (the paper's complex experiment).

`EnvConfig.hidden_pedestrians` = k turns the last k scripted walkers of an episode into such walkers.
Each one starts with its disc touching a wall face (its surface 0.05-0.3 m from the wall; in a doorway
that is the door's jamb), beside the robot's shortest route from its start to its goal and off it (so
that while it waits it closes nothing), preferably out of sight of the route a few metres before the
point it crosses (the robot's lidar shadow). It stands until a release time, then walks at the config's
pedestrian speed straight across the route to a point 1.5-3 m beyond it, off the route and apart
from the other agents' starts and the other hidden walkers' stops, and stays there. The release time is drawn so that it reaches the route about when a robot driving the route at
its preferred speed would get there (0-1.5 s before): a time-triggered ambush, which needs no reactive
controller (the random walker's speed redraw releases it: plan speed 0, speed range (v, v), period =
the release time; see `marl_evo.controllers.scripted.RandomWalk`).

Everything is drawn from the episode seed's own child stream (`hidden_stream`), so the rest of the
episode is unchanged and k = 0 (the default) leaves every scenario as it was, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.maps import Map
from marl_evo.rng import STREAMS
from marl_evo.world.placement import PATH_MARGIN, PREFERRED_GAP
from marl_evo.world.walkers import SCRIPTED_WALKERS, AgentPlan, WalkerPaths

WALL_BAND = 0.15
"""Width [m] of the band of start centres, from the walker's radius + `PATH_MARGIN` (rounded up to
5 cm) from the walls outwards, that counts as touching a wall: the disc's surface is 0.05-0.3 m from it."""
ROUTE_GAP = 0.3
"""Least gap [m] between a waiting walker's disc and the robot's disc anywhere on its route."""
ROUTE_REACH = 3.0
"""Largest distance [m] from a hidden start to the robot's route."""
AHEAD_MIN, BEHIND_GOAL = 2.0, 1.0
"""The crossing lies at least this far [m] along the route from the start, and this far before the goal."""
SIGHT_BACK = 3.0
"""A start counts as hidden when a wall blocks the line to it from the route point this far [m]
before its crossing point."""
CROSS_BEYOND = (3.0, 2.5, 2.0, 1.5)
"""Tried distances [m] the walk goes past the route: the first whose walk is clear and whose end keeps
the walker `ROUTE_GAP` off the robot's disc on the route is taken (a start with none is not used)."""
EARLY = (0.0, 1.5)
"""The walker reaches the route this many seconds (uniform) before the robot's nominal arrival."""
LATE_MARGIN = 2.0
"""The crossing is reached at the robot's preferred speed at least this long [s] before the time limit."""
MAX_CANDIDATES = 64
"""Candidate starts checked for a clear walk and for sight per walker (a random subset)."""
CROSSINGS = 6
"""Route points tried as the crossing of each candidate start: the nearest and others within reach."""
CHUNK, CHUNKS = 32, 4
"""(start, crossing) pairs checked at a time, in random order, until one out of sight is found (at most
``CHUNKS`` times; then one in sight)."""


def hidden_stream(seed: int) -> np.random.Generator:
    """The episode seed's child stream for hidden walkers: the child after the named `STREAMS`."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(len(STREAMS),)))


def hide_walkers(world_map: Map, config: EnvConfig, robot, pedestrians: list, rng: np.random.Generator) -> list:
    """``pedestrians`` with the last ``config.hidden_pedestrians`` scripted walkers made hidden walkers
    for the route of ``robot`` (an `AgentSpec`). A walker for which no start is found (no wall near the
    route, a route too short) is left as it was."""
    from scipy.spatial import cKDTree  # lazy: scipy.spatial takes about half a second to import

    k = config.hidden_pedestrians
    chosen = [i for i, a in enumerate(pedestrians) if a.controller in SCRIPTED_WALKERS][-k:] if k else []
    if not chosen:
        return list(pedestrians)
    route = _route(world_map, tuple(robot.position.tolist()), tuple(robot.goal.tolist()), config.robot_radius)
    if route is None:
        return list(pedestrians)
    tree = cKDTree(route[0])
    bands: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    out = list(pedestrians)
    stops: list[tuple[np.ndarray, float]] = []  # where the hidden walkers placed so far stop
    for i in chosen:
        wall = math.ceil((out[i].radius + PATH_MARGIN) / 0.05 - 1e-9) * 0.05  # a few cached masks
        if wall not in bands:
            bands[wall] = _band(world_map, tree, wall)
        others = [(robot.position, robot.radius), (robot.goal, robot.radius)] + [
            (a.position, a.radius) for j, a in enumerate(out) if j != i]
        walker = _hidden_walker(world_map, config, out[i], route, tree, bands[wall], others + stops, rng)
        if walker is not None:
            out[i] = walker
            stops.append((walker.plan.waypoints[0], walker.radius))
    return out


def _band(world_map: Map, tree, wall: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid cell centres whose distance to the walls lies in [wall, wall + `WALL_BAND`) and within
    `ROUTE_REACH` of the route, with their distance to it and the index of the nearest route point."""
    band = world_map.clearance_mask(wall) & ~world_map.clearance_mask(wall + WALL_BAND)
    spots = world_map.cell_centres(np.argwhere(band))
    d_route, nearest = tree.query(spots, distance_upper_bound=ROUTE_REACH)
    near = np.isfinite(d_route)
    return spots[near], d_route[near], nearest[near]


@lru_cache(maxsize=8)
def _route(world_map: Map, start: tuple[float, float], goal: tuple[float, float], radius: float):
    """The robot's shortest route as points 0.1 m apart [P, 2] and their distances along it [P]."""
    path = world_map.shortest_path(np.array(start), np.array(goal), radius)
    if path is None:
        return None
    seg = np.diff(path, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    along = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.linspace(0.0, along[-1], max(2, int(math.ceil(along[-1] / 0.1)) + 1))
    points = np.stack([np.interp(s, along, path[:, 0]), np.interp(s, along, path[:, 1])], axis=1)
    points.setflags(write=False)
    s.setflags(write=False)
    return points, s


def _hidden_walker(world_map: Map, config: EnvConfig, agent, route, tree, band, others, rng: np.random.Generator):
    """A hidden walker in place of ``agent`` (same radius), or None where no start fits."""
    points, along = route
    spots, d_route, nearest = band
    radius = agent.radius
    latest = min(along[-1] - BEHIND_GOAL, config.robot_speed * (config.time_limit - LATE_MARGIN))
    ok = (d_route >= radius + config.robot_radius + ROUTE_GAP) & (along[nearest] >= AHEAD_MIN) & (along[nearest] <= latest)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return None
    pos = np.array([p for p, _ in others]).reshape(-1, 2)
    rad = np.array([r for _, r in others])
    gap = (np.linalg.norm(spots[idx, None] - pos[None], axis=-1) - rad[None] - radius).min(axis=1)
    apart = max(config.start_clearance, PREFERRED_GAP)
    idx = idx[gap >= apart]
    if len(idx) > MAX_CANDIDATES:
        idx = np.sort(rng.choice(idx, MAX_CANDIDATES, replace=False))
    if len(idx) == 0:
        return None
    # crossings: the nearest route point and a few more within reach of each start
    pairs = []
    for k, near in zip(idx, tree.query_ball_point(spots[idx], ROUTE_REACH)):
        near = np.asarray(near, dtype=np.int64)
        more = rng.choice(near, min(CROSSINGS - 1, len(near)), replace=False) if len(near) else near
        pairs += [(k, int(nearest[k]))] + [(k, int(m)) for m in more if m != nearest[k]]
    idx, crossing = (np.array(v, dtype=np.int64) for v in zip(*pairs))
    ahead = (along[crossing] >= AHEAD_MIN) & (along[crossing] <= latest)
    idx, crossing = idx[ahead], crossing[ahead]
    order = rng.permutation(len(idx))
    walks = WalkerPaths(world_map)
    beyond = np.array(CROSS_BEYOND)
    fallback = None
    for chunk in np.array_split(order, max(1, math.ceil(len(order) / CHUNK)))[:CHUNKS]:  # most find one
        found = _walks(world_map, walks, tree, points, along, spots, idx[chunk], crossing[chunk], beyond,
                       radius + PATH_MARGIN, radius + config.robot_radius + ROUTE_GAP, (pos, rad + radius + apart))
        if found is None:
            continue
        hidden = found[-1]
        if hidden.any():
            found = tuple(f[hidden] for f in found)
            break
        fallback = found if fallback is None else fallback
    else:
        if fallback is None:
            return None
        found = fallback
    start, cross, unit, end, crossing, _ = found
    pick = int(rng.integers(len(start)))
    p, q = start[pick], cross[pick]
    v = config.pedestrian_speed
    arrival = float(along[crossing[pick]]) / config.robot_speed
    release = arrival - float(np.hypot(*(q - p))) / max(v, 1e-9) - float(rng.uniform(*EARLY))
    release = max(release, config.dt)
    plan = AgentPlan(waypoints=end[pick][None].copy(), speed=0.0, speed_range=(v, v), period=release)
    return replace(agent, controller="random_walk", position=p.copy(), goal=p.copy(), plan=plan,
                   heading=float(np.arctan2(unit[pick, 1], unit[pick, 0])), v_max=v, max_turn=np.pi)


def _walks(world_map: Map, walks, tree, points, along, spots, idx, crossing, beyond, wall_clearance: float,
           route_clearance: float, keep_off: tuple[np.ndarray, np.ndarray]):
    """Of the (start, crossing) pairs, those whose walk across the route to one of the ``beyond``
    distances past it is clear of the walls and ends ``route_clearance`` off the route and outside the
    discs ``keep_off`` (centres [m, 2], radii [m]: the other agents and stops): (start, crossing point,
    direction, end, crossing index, hidden from the route `SIGHT_BACK` before it), or None."""
    start, cross = spots[idx], points[crossing]
    unit = (cross - start) / np.maximum(np.hypot(*(cross - start).T), 1e-9)[:, None]
    ends = cross[:, None] + beyond[None, :, None] * unit[:, None]  # [c, b, 2]
    c, b = len(idx), len(beyond)
    clear = walks.clear(np.repeat(start, b, 0), ends.reshape(-1, 2), np.full(c * b, wall_clearance)).reshape(c, b)
    fine = clear & (tree.query(ends.reshape(-1, 2))[0].reshape(c, b) >= route_clearance)
    centres, reach = keep_off
    fine &= (np.linalg.norm(ends[:, :, None] - centres[None, None], axis=-1) >= reach[None, None]).all(axis=-1)
    ok = fine.any(axis=1)
    if not ok.any():
        return None
    end = ends[ok, np.argmax(fine[ok], axis=1)]
    view = points[np.searchsorted(along, along[crossing[ok]] - SIGHT_BACK).clip(0, len(along) - 1)]
    hidden = ~np.asarray(world_map.segment_is_free(view, start[ok]), dtype=bool)
    return start[ok], cross[ok], unit[ok], end, crossing[ok], hidden
