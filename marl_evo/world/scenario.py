"""One episode's initial conditions, drawn from an `EnvConfig` and a seed: map, robot, pedestrians.

A `Scenario` is plain data (JaxNav's "levels are data"): the batched world loads it into an
environment slot, and the same (config, seed) always gives the same scenario. The pedestrian
generator follows the paper's "Dynamic Obstacles": ``pedestrian_number`` walkers, a fraction
``pedestrian_policy`` of them hard (circle and random walkers, half each on average), the rest linear,
with speeds set by ``pedestrian_speed``. Every path is drawn in free space with the walker's radius as
clearance, so that it is walkable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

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
    """A map and its agents (index 0: the robot); ``key`` seeds the in-episode counter stream."""

    config: EnvConfig
    seed: int
    map: Map
    agents: tuple[AgentSpec, ...]
    key: np.uint64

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


def map_for(config: EnvConfig, seed: int, map_pool: int | None = None) -> Map:
    """The map of an episode: its own (seeded from the episode) or one of ``map_pool`` cached maps."""
    rng = episode_generators(seed)["map"]
    if map_pool is None:
        return generate_map(config, rng)
    return _cached_map(config, int(rng.integers(map_pool)))


def build_scenario(
    config: EnvConfig,
    seed: int,
    *,
    pedestrian_controller: str | None = None,
    map_pool: int | None = None,
) -> Scenario:
    """Draw an episode. ``pedestrian_controller`` overrides the config's scripted mix for every pedestrian
    (e.g. "policy", "static"); such pedestrians get goals of their own drawn like the robot's."""
    gens = episode_generators(seed)
    world_map = map_for(config, seed, map_pool)
    robot_rng, ped_rng = gens["robot"], gens["pedestrians"]

    start, goal = draw_start_goal(world_map, config, robot_rng, config.robot_radius)
    robot = AgentSpec(
        controller="external",
        position=start,
        heading=float(robot_rng.uniform(-np.pi, np.pi)),
        radius=config.robot_radius,
        v_max=config.robot_speed,
        max_turn=config.robot_max_turn,
        goal=goal,
    )
    agents = [robot]
    n = config.pedestrian_number
    names = (
        [pedestrian_controller] * n
        if pedestrian_controller is not None
        else pedestrian_controllers(n, config.pedestrian_policy, ped_rng)
    )
    radii = ped_rng.uniform(config.pedestrian_radius_min, config.pedestrian_radius_max, n)
    taken = [(start, config.robot_radius), (goal, config.robot_radius)]
    for name, r in zip(names, radii):
        agents.append(_pedestrian(name, float(r), world_map, config, ped_rng, taken))
        taken.append((agents[-1].position, float(r)))
    return Scenario(config, seed, world_map, tuple(agents), episode_key(seed))


def draw_start_goal(
    world_map: Map, config: EnvConfig, rng: np.random.Generator, radius: float, tries: int = 200
) -> tuple[np.ndarray, np.ndarray]:
    """A start and a reachable goal whose straight distance lies in [goal_distance_min, goal_distance_max]."""
    clearance = radius + 0.1
    lo, hi = config.goal_distance_min, config.goal_distance_max
    best = None
    for _ in range(tries):
        start = world_map.sample_free(rng, 1, clearance)[0]
        goals = world_map.sample_free(rng, 16, clearance)
        d = np.linalg.norm(goals - start, axis=1)
        ok = np.flatnonzero((d >= lo) & (d <= hi))
        for i in ok:
            if np.isfinite(world_map.shortest_path_length(start, goals[i], radius)):
                return start, goals[i]
        if best is None and len(d):
            best = (start, goals[int(np.argmax(np.minimum(d, hi)))])
    if best is not None and np.isfinite(world_map.shortest_path_length(best[0], best[1], radius)):
        return best
    raise RuntimeError(
        f"no start and goal {lo:g}-{hi:g} m apart found in a {world_map.family} map after {tries} tries; "
        "widen goal_distance_min/goal_distance_max"
    )


def _far_from(points: np.ndarray, r: float, taken: list[tuple[np.ndarray, float]], gap: float) -> np.ndarray:
    ok = np.ones(len(points), bool)
    for p, rp in taken:
        ok &= np.linalg.norm(points - p, axis=1) >= r + rp + gap
    return ok


def _pedestrian(
    name: str,
    r: float,
    world_map: Map,
    config: EnvConfig,
    rng: np.random.Generator,
    taken: list[tuple[np.ndarray, float]],
) -> AgentSpec:
    clearance = r + PATH_MARGIN
    candidates = world_map.sample_free(rng, 16, clearance)
    ok = np.flatnonzero(_far_from(candidates, r, taken, 0.3))
    start = candidates[ok[0]] if len(ok) else candidates[0]
    mean = config.pedestrian_speed
    spread = config.pedestrian_speed_spread
    v_top = max(mean * (1 + spread), 1e-6)
    plan = AgentPlan()
    goal = start.copy()
    if name == "linear":
        plan = _linear_plan(world_map, start, clearance, mean, rng)
    elif name == "circle":
        plan, start = _circle_plan(world_map, start, clearance, mean * rng.uniform(1 - spread, 1 + spread), rng)
        goal = start.copy()
    elif name == "random_walk":
        plan = _random_walk_plan(world_map, start, clearance, config, rng)
    elif name not in ("static",):
        # a non-scripted controller (a policy, a classical model): a goal of its own, drawn like the robot's
        start, goal = draw_start_goal(world_map, config, rng, r)
        v_top = mean
    return AgentSpec(
        controller=name,
        position=np.asarray(start, float),
        heading=float(rng.uniform(-np.pi, np.pi)),
        radius=r,
        v_max=v_top if name not in ("linear", "static") else max(mean, 1e-6),
        max_turn=np.pi if name in ("static", "linear", "circle", "random_walk") else config.robot_max_turn,
        goal=np.asarray(goal, float),
        plan=plan,
    )


def segments_clear(world_map: Map, a: np.ndarray, b: np.ndarray, clearance: float) -> np.ndarray:
    """For segments a[i] -> b[i] starting in free space with ``clearance``, whether a disc of radius
    ``clearance`` can walk straight along them (the compiled disc sweep against the walls)."""
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    walls = world_map.walls
    if len(walls) == 0:
        return np.ones(len(a), bool)
    m = len(a)
    frac = sweep_discs(
        a[None], (b - a)[None], np.full((1, m), float(clearance)), np.ones((1, m), bool),
        walls[None], np.array([len(walls)]), skin=0.0,
    )[0]
    return frac >= 1.0


def _linear_plan(world_map: Map, start: np.ndarray, clearance: float, speed: float, rng) -> AgentPlan:
    """Back and forth between the start and a point 3-10 m away in a straight free line."""
    for _ in range(8):
        angles = rng.uniform(-np.pi, np.pi, 16)
        lengths = rng.uniform(3.0, 10.0, 16)
        ends = start + lengths[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
        ok = np.flatnonzero(segments_clear(world_map, np.repeat(start[None], 16, 0), ends, clearance))
        if len(ok):
            end = ends[ok[0]]
            return AgentPlan(waypoints=np.stack([end, start]), speed=speed, speed_range=(speed, speed))
    # a cramped spot: shorter legs
    for scale in (1.5, 0.75):
        angles = rng.uniform(-np.pi, np.pi, 32)
        ends = start + scale * np.stack([np.cos(angles), np.sin(angles)], 1)
        ok = np.flatnonzero(segments_clear(world_map, np.repeat(start[None], 32, 0), ends, clearance))
        if len(ok):
            return AgentPlan(waypoints=np.stack([ends[ok[0]], start]), speed=speed, speed_range=(speed, speed))
    return AgentPlan(waypoints=start[None].copy())


def _circle_plan(world_map: Map, start: np.ndarray, clearance: float, speed: float, rng):
    """A circle of radius 1-3 m through free space; returns the plan and the start on the circle."""
    k = 24
    phis = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    ring = np.stack([np.cos(phis), np.sin(phis)], 1)
    for radius in (3.0, 2.0, 1.5, 1.0, 0.6):
        for _ in range(4):
            r = radius * rng.uniform(0.8, 1.0)
            phase = rng.uniform(-np.pi, np.pi)
            center = start - r * np.array([np.cos(phase), np.sin(phase)])
            pts = center + r * ring
            if segments_clear(world_map, pts, np.roll(pts, -1, axis=0), clearance).all():
                omega = speed / r * (1.0 if rng.random() < 0.5 else -1.0)
                return AgentPlan(circle_center=tuple(center), circle_radius=r, circle_omega=omega, circle_phase=phase), start
    return AgentPlan(waypoints=start[None].copy()), start


def _random_walk_plan(world_map: Map, start: np.ndarray, clearance: float, config: EnvConfig, rng) -> AgentPlan:
    """A chain of nearby waypoints, each reachable in a straight line from the previous one, walked forth
    and back; a new speed around the mean every ``random_walk_period`` seconds (drawn during the step)."""
    mean, spread = config.pedestrian_speed, config.pedestrian_speed_spread
    points = [start]
    for _ in range(MAX_WAYPOINTS // 2):
        here = points[-1]
        angles = rng.uniform(-np.pi, np.pi, 12)
        lengths = rng.uniform(0.5, config.random_walk_range, 12)
        ends = here + lengths[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
        ok = np.flatnonzero(segments_clear(world_map, np.repeat(here[None], 12, 0), ends, clearance))
        points.append(ends[ok[0]] if len(ok) else here)
    waypoints = np.array(points[1:] + points[-2::-1])  # forth, then back to the start: every leg is walkable
    low, high = mean * (1 - spread), mean * (1 + spread)
    return AgentPlan(
        waypoints=waypoints,
        speed=float(rng.uniform(low, high)),
        speed_range=(low, high),
        period=config.random_walk_period,
    )
