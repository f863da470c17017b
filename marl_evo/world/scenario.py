"""One episode's initial conditions, drawn from an `EnvConfig` and a seed: map, robot, pedestrians.

A `Scenario` is plain data (JaxNav's "levels are data"): the batched world loads it into an
environment slot, and the same (config, seed) always gives the same scenario. The pedestrian
generator follows the paper's "Dynamic Obstacles": ``pedestrian_number`` walkers, a fraction
``pedestrian_policy`` of them hard (circle and random walkers, half each on average), the rest linear,
with speeds set by ``pedestrian_speed``. Every path is drawn in free space with the walker's radius as
clearance, so that it is walkable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numba import njit

from marl_evo.config import EnvConfig
from marl_evo.maps import Map, generate_map
from marl_evo.rng import episode_generators, episode_key
from marl_evo.world.geometry import sweep_discs
from marl_evo.world.state import MAX_WAYPOINTS

PATH_MARGIN = 0.05
"""Extra clearance [m] kept between a walker's path and the walls."""


@dataclass(frozen=True)
class AgentPlan:
    """What a scripted controller needs to drive one agent: waypoints cycled through at a speed (redrawn
    in ``speed_range`` every ``period`` seconds), or a circle."""

    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    speed: float = 0.0
    speed_range: tuple[float, float] = (0.0, 0.0)
    period: float = np.inf
    circle_center: tuple[float, float] = (0.0, 0.0)
    circle_radius: float = 0.0
    circle_omega: float = 0.0
    circle_phase: float = 0.0


@dataclass(frozen=True)
class AgentSpec:
    """One agent at the start of an episode."""

    controller: str
    position: np.ndarray
    heading: float
    radius: float
    v_max: float
    max_turn: float
    goal: np.ndarray
    plan: AgentPlan = field(default_factory=AgentPlan)
    wall_blocked: bool = True


@dataclass(frozen=True)
class Scenario:
    """A map and its agents (index 0: the robot); ``key`` seeds the in-episode counter stream;
    ``map_index``: which cached map of the config it uses (None: a map of its own)."""

    config: EnvConfig
    seed: int
    map: Map
    agents: tuple[AgentSpec, ...]
    key: np.uint64
    map_index: int | None = None

    @property
    def num_agents(self) -> int:
        return len(self.agents)


def pedestrian_controllers(n: int, hard_fraction: float, rng: np.random.Generator) -> list[str]:
    """Controller names for n pedestrians: round(fraction * n) hard ones, each circle or random walk."""
    n_hard = int(round(hard_fraction * n))
    hard = ["circle" if c else "random_walk" for c in rng.random(n_hard) < 0.5]
    names = hard + ["linear"] * (n - n_hard)
    order = rng.permutation(n)
    return [names[i] for i in order]


@lru_cache(maxsize=256)
def _cached_map(config: EnvConfig, map_seed: int) -> Map:
    return generate_map(config, map_seed)


def map_for(config: EnvConfig, seed: int, map_pool: int | None = None, map_index: int | None = None) -> Map:
    """The map of an episode: its own (seeded from the episode) or one of ``map_pool`` cached maps.
    ``map_index`` picks cached map number ``map_index`` directly (the map a pool draw of that number
    gives), so that an evaluation can say which of its maps each episode uses."""
    return _map_from(config, episode_generators(seed), map_pool, map_index)[0]


def cached_map(config: EnvConfig, map_index: int) -> Map:
    """Cached map number ``map_index`` of ``config`` (what `map_for` gives for that number)."""
    return _cached_map(config, int(map_index))


def _map_from(config: EnvConfig, streams: Mapping[str, np.random.Generator], map_pool: int | None,
              map_index: int | None) -> tuple[Map, int | None]:
    if map_index is not None:
        if isinstance(map_index, bool) or not isinstance(map_index, (int, np.integer)) or map_index < 0:
            raise ValueError(f"map_index = {map_index!r}: expected a non-negative integer")
        return _cached_map(config, int(map_index)), int(map_index)
    rng = streams["map"]
    if map_pool is None:
        return generate_map(config, rng), None
    index = int(rng.integers(map_pool))
    return _cached_map(config, index), index


def build_scenario(
    config: EnvConfig,
    seed: int,
    *,
    pedestrian_controller: str | None = None,
    map_pool: int | None = None,
    map_index: int | None = None,
) -> Scenario:
    """Draw an episode. ``pedestrian_controller`` overrides the config's scripted mix for every pedestrian
    (e.g. "policy", "static"); such pedestrians get goals of their own drawn like the robot's."""
    gens = episode_generators(seed)
    world_map, map_index = _map_from(config, gens, map_pool, map_index)
    robot_rng, rng = gens["robot"], gens["pedestrians"]

    start, goal = draw_start_goal(world_map, config, robot_rng)
    heading = float(robot_rng.uniform(-np.pi, np.pi))
    robot = AgentSpec(
        controller="external",
        position=start,
        heading=_toward(start, goal) if config.initial_heading == "goal" else heading,
        radius=config.robot_radius,
        v_max=config.robot_speed,
        max_turn=config.robot_max_turn,
        goal=goal,
    )
    n = config.pedestrian_number
    names = (
        [pedestrian_controller] * n
        if pedestrian_controller is not None
        else pedestrian_controllers(n, config.pedestrian_policy, rng)
    )
    radii = rng.uniform(config.pedestrian_radius_min, config.pedestrian_radius_max, n)
    headings = rng.uniform(-np.pi, np.pi, n)
    starts = _pedestrian_starts(world_map, radii, [(start, config.robot_radius), (goal, config.robot_radius)], rng)
    goals = starts.copy()
    plans: list[AgentPlan] = [AgentPlan(waypoints=p[None].copy()) for p in starts]
    kinds = np.array(names, dtype=object)
    mean, spread = config.pedestrian_speed, config.pedestrian_speed_spread
    walkers = WalkerPaths(world_map)
    linear = np.flatnonzero(kinds == "linear")
    for i, plan in zip(linear, walkers.linear(starts[linear], radii[linear], mean, rng)):
        plans[i] = plan
    circle = np.flatnonzero(kinds == "circle")
    speeds = mean * rng.uniform(1 - spread, 1 + spread, len(circle))
    for i, plan in zip(circle, walkers.circle(starts[circle], radii[circle], speeds, rng)):
        plans[i] = plan
    walk = np.flatnonzero(kinds == "random_walk")
    for i, plan in zip(walk, walkers.random_walk(starts[walk], radii[walk], config, rng)):
        plans[i] = plan
    agents = [robot]
    for i, name in enumerate(names):
        scripted = name in SCRIPTED_WALKERS
        if not scripted:  # a policy or a classical model: a goal of its own, drawn like the robot's
            starts[i], goals[i] = draw_start_goal(world_map, config, rng)
            if config.initial_heading == "goal":
                headings[i] = _toward(starts[i], goals[i])
        agents.append(
            AgentSpec(
                controller=name,
                position=starts[i],
                heading=float(headings[i]),
                radius=float(radii[i]),
                v_max=(mean * (1 + spread) if name in ("circle", "random_walk") else mean) if scripted else mean,
                max_turn=np.pi if scripted else config.robot_max_turn,
                goal=goals[i],
                plan=plans[i],
            )
        )
    return Scenario(config, seed, world_map, tuple(agents), episode_key(seed), map_index)


def _toward(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


SCRIPTED_WALKERS = frozenset({"static", "linear", "circle", "random_walk"})
"""Controllers that follow a drawn plan; every other controller gets a goal of its own."""


def draw_start_goal(
    world_map: Map, config: EnvConfig, rng: np.random.Generator, tries: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """A start and a goal whose straight distance lies in [goal_distance_min, goal_distance_max], both
    with the robot's clearance (+0.1 m); the map is connected for such a disc, so the goal is reachable.
    A map too small for goal_distance_min gives the farthest pair found within goal_distance_max."""
    clearance = config.robot_radius + 0.1
    lo, hi = config.goal_distance_min, config.goal_distance_max
    best, best_d = None, -1.0
    for _ in range(tries):
        points = world_map.sample_free(rng, 32, clearance)
        start, goals = points[0], points[1:]
        d = np.linalg.norm(goals - start, axis=1)
        ok = np.flatnonzero((d >= lo) & (d <= hi))
        if len(ok):
            return start, goals[ok[0]]
        d = np.where(d <= hi, d, -1.0)
        if d.max() > best_d:
            best, best_d = (start, goals[int(np.argmax(d))]), float(d.max())
    if best is None:
        raise RuntimeError(f"no start and goal within {hi:g} m found in a {world_map.family} map")
    return best


def _pedestrian_starts(
    world_map: Map, radii: np.ndarray, taken: list[tuple[np.ndarray, float]], rng: np.random.Generator
) -> np.ndarray:
    """Start points with each walker's clearance, kept apart from the robot's start and goal and from each
    other where space allows."""
    n = len(radii)
    if n == 0:
        return np.zeros((0, 2))
    clearance = float(radii.max()) + PATH_MARGIN
    candidates = world_map.sample_free(rng, 4 * n + 8, clearance)
    taken_pos = np.array([p for p, _ in taken], dtype=np.float64).reshape(-1, 2)
    taken_r = np.array([r for _, r in taken], dtype=np.float64)
    return candidates[_pick_apart(candidates, taken_pos, taken_r, np.asarray(radii, dtype=np.float64), START_GAP)]


START_GAP = 0.3
"""Gap [m] kept between pedestrians' start discs (and the robot's start and goal) where space allows."""


@njit(cache=True, error_model="numpy")
def _pick_apart(candidates, taken_pos, taken_r, radii, gap):  # pragma: no cover - compiled
    """Greedy picks, one per radius in order: the first unused candidate whose disc keeps ``gap`` from
    every disc placed so far (the taken ones first), else the first unused one (else candidate 0)."""
    m, t, n = len(candidates), len(taken_r), len(radii)
    placed = np.empty((t + n, 2))
    placed_r = np.empty(t + n)
    placed[:t] = taken_pos
    placed_r[:t] = taken_r
    used = np.zeros(m, np.bool_)
    picks = np.empty(n, np.int64)
    k = t
    for i in range(n):
        r = radii[i]
        pick = -1
        first_unused = -1
        for c in range(m):
            if used[c]:
                continue
            if first_unused < 0:
                first_unused = c
            ok = True
            for j in range(k):
                d = math.hypot(candidates[c, 0] - placed[j, 0], candidates[c, 1] - placed[j, 1])
                if not d >= r + placed_r[j] + gap:
                    ok = False
                    break
            if ok:
                pick = c
                break
        if pick < 0:
            pick = first_unused if first_unused >= 0 else 0
        used[pick] = True
        picks[i] = pick
        placed[k] = candidates[pick]
        placed_r[k] = r
        k += 1
    return picks


class WalkerPaths:
    """Draws walkable paths for many walkers at once: every candidate leg of every walker is checked in
    one compiled disc sweep against the map's walls."""

    def __init__(self, world_map: Map) -> None:
        self.walls = world_map.walls[None]
        self.n_walls = np.array([len(world_map.walls)])

    def clear(self, a: np.ndarray, b: np.ndarray, clearance: np.ndarray) -> np.ndarray:
        """Whether discs of radius ``clearance`` walk a[i] -> b[i] untouched (a[i] in free space)."""
        m = len(a)
        if m == 0 or self.n_walls[0] == 0:
            return np.ones(m, bool)
        frac = sweep_discs(a[None], (b - a)[None], np.asarray(clearance, float)[None], np.ones((1, m), bool),
                           self.walls, self.n_walls, skin=0.0)
        return frac[0] >= 1.0

    def _first_ok(self, starts, clearance, lengths, angles):
        """For each walker (rows), the first candidate end (columns) reachable in a straight line, or NaN."""
        n, k = lengths.shape
        ends = starts[:, None, :] + lengths[..., None] * np.stack([np.cos(angles), np.sin(angles)], -1)
        ok = self.clear(np.repeat(starts, k, 0), ends.reshape(-1, 2), np.repeat(clearance, k)).reshape(n, k)
        first = np.argmax(ok, axis=1)
        chosen = ends[np.arange(n), first]
        chosen[~ok.any(axis=1)] = np.nan
        return chosen

    def linear(self, starts, radii, speed: float, rng) -> list[AgentPlan]:
        """Back and forth between the start and a point 3-10 m away (shorter legs in cramped spots)."""
        n = len(starts)
        clearance = radii + PATH_MARGIN
        ends = self._first_ok(starts, clearance, rng.uniform(3.0, 10.0, (n, 32)), rng.uniform(-np.pi, np.pi, (n, 32)))
        for scale in (1.5, 0.75):
            missing = np.isnan(ends[:, 0])
            if not missing.any():
                break
            k = int(missing.sum())
            ends[missing] = self._first_ok(starts[missing], clearance[missing], np.full((k, 32), scale),
                                           rng.uniform(-np.pi, np.pi, (k, 32)))
        legs = np.stack([ends, starts], axis=1)  # [n, 2, 2]: out to the end, back to the start
        return [
            AgentPlan(waypoints=legs[i, 1:]) if np.isnan(ends[i, 0])
            else AgentPlan(waypoints=legs[i], speed=speed, speed_range=(speed, speed))
            for i in range(n)
        ]

    def circle(self, starts, radii, speeds, rng, chords: int = 24) -> list[AgentPlan]:
        """A circle of radius 0.6-3 m through the start, inside free space."""
        n = len(starts)
        if n == 0:
            return []
        levels = np.array([3.0, 2.0, 1.5, 1.0, 0.6])
        tries = 4
        sizes = (levels[None, :, None] * rng.uniform(0.8, 1.0, (n, len(levels), tries))).reshape(n, -1)
        phases = rng.uniform(-np.pi, np.pi, sizes.shape)
        centers = starts[:, None, :] - sizes[..., None] * np.stack([np.cos(phases), np.sin(phases)], -1)
        phi = np.linspace(0.0, 2 * np.pi, chords, endpoint=False)
        ring = np.stack([np.cos(phi), np.sin(phi)], -1)
        pts = centers[:, :, None, :] + sizes[..., None, None] * ring  # [n, c, chords, 2]
        a = pts.reshape(-1, 2)
        b = np.roll(pts, -1, axis=2).reshape(-1, 2)
        clearance = np.repeat(radii + PATH_MARGIN, sizes.shape[1] * chords)
        ok = self.clear(a, b, clearance).reshape(n, -1, chords).all(axis=2)
        plans = []
        for i in range(n):
            if not ok[i].any():
                plans.append(AgentPlan(waypoints=starts[i][None].copy()))
                continue
            j = int(np.argmax(ok[i]))
            direction = 1.0 if rng.random() < 0.5 else -1.0
            plans.append(AgentPlan(circle_center=tuple(centers[i, j]), circle_radius=float(sizes[i, j]),
                                   circle_omega=direction * float(speeds[i]) / float(sizes[i, j]),
                                   circle_phase=float(phases[i, j])))
        return plans

    def random_walk(self, starts, radii, config: EnvConfig, rng) -> list[AgentPlan]:
        """Chains of nearby waypoints, each reachable in a straight line from the previous one, walked forth
        and back; a new speed around the mean every ``random_walk_period`` seconds (drawn in the step)."""
        n = len(starts)
        if n == 0:
            return []
        clearance = radii + PATH_MARGIN
        chain = [starts]
        for _ in range(MAX_WAYPOINTS // 2):
            here = chain[-1]
            nxt = self._first_ok(here, clearance, rng.uniform(0.5, config.random_walk_range, (n, 12)),
                                 rng.uniform(-np.pi, np.pi, (n, 12)))
            stuck = np.isnan(nxt[:, 0])
            nxt[stuck] = here[stuck]
            chain.append(nxt)
        points = np.stack(chain, axis=1)  # [n, 17, 2]
        waypoints = np.concatenate([points[:, 1:], points[:, -2::-1]], axis=1)  # forth, then back to the start
        mean, spread = config.pedestrian_speed, config.pedestrian_speed_spread
        low, high = mean * (1 - spread), mean * (1 + spread)
        speeds = rng.uniform(low, high, n)
        return [AgentPlan(waypoints=waypoints[i], speed=float(speeds[i]), speed_range=(low, high),
                          period=config.random_walk_period) for i in range(n)]
