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
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.maps import Map, generate_map
from marl_evo.rng import episode_generators, episode_key
from marl_evo.world.placement import (
    PATH_MARGIN,
    PREFERRED_GAP,
    PlacementError,
    describe_config,
    draw_start_goal,
    goal_driven_starts_goals,
    pedestrian_starts,
    separate_discs,
)
from marl_evo.world.reachability import DISC_MARGIN, robot_can_reach, robot_path
from marl_evo.world.stepping_out import hidden_stream, hide_walkers
from marl_evo.world.walkers import SCRIPTED_WALKERS, AgentPlan, WalkerPaths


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

    @property
    def stands(self) -> bool:
        """A scripted agent that never moves: the static controller, or a walker whose plan has no path
        (no room for a leg or a circle) or no speed."""
        if self.controller not in SCRIPTED_WALKERS:
            return False
        if self.controller == "static":
            return True
        plan = self.plan
        if plan.circle_radius > 0.0:
            return plan.circle_omega == 0.0
        if plan.speed_range[1] <= 0.0 or len(plan.waypoints) == 0:
            return True
        here = self.position.tolist()
        return all(p == here for p in plan.waypoints.tolist())  # every waypoint where it stands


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
    hide: bool = True,
) -> Scenario:
    """Draw an episode. ``pedestrian_controller`` overrides the config's scripted mix for every pedestrian
    (e.g. "policy", "static"); such pedestrians get goals of their own drawn like the robot's.

    Agents start ``config.start_clearance`` apart and goal-driven agents' goals keep the same gap
    (`marl_evo.world.placement`). With ``config.hidden_pedestrians`` (and no override), the last such
    scripted walkers start hidden against a wall and step out across the robot's route
    (`marl_evo.world.stepping_out`; ``hide`` False leaves that to a caller that moves the robot
    first). When some agents stand still, those that would close the robot's way
    to its goal are moved (`marl_evo.world.reachability`), so that every episode can be solved."""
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
    for attempt in range(CROWD_DRAWS):
        try:
            pedestrians = _draw_pedestrians(world_map, config, robot, pedestrian_controller, rng)
            break
        except PlacementError:  # a crowded room: the next draw of the same stream starts elsewhere
            if attempt == CROWD_DRAWS - 1:
                raise
    if hide and config.hidden_pedestrians and pedestrian_controller is None:
        pedestrians = hide_walkers(world_map, config, robot, pedestrians, hidden_stream(seed))
    if any(a.stands for a in pedestrians):
        pedestrians = _clear_the_way(world_map, config, robot, pedestrians, rng)
    return Scenario(config, seed, world_map, (robot, *pedestrians), episode_key(seed), map_index)


CROWD_DRAWS = 3
"""Draws of the pedestrians tried before a crowd that cannot be placed apart is given up."""


def _clear_the_way(world_map: Map, config: EnvConfig, robot: AgentSpec, pedestrians: list[AgentSpec],
                   rng: np.random.Generator) -> list[AgentSpec]:
    """The pedestrians with every standing one that closes the robot's way moved elsewhere.

    Standing agents are taken in order and kept while the robot can still reach its goal around them;
    those that would close the way are moved (drawn from ``rng``, apart from every agent as at the
    start) off a shortest path of the robot around the kept ones, so the way stays open. Scenarios whose
    standing agents leave the way open are unchanged."""
    standing = [i for i, a in enumerate(pedestrians) if a.stands]
    out = list(pedestrians)

    def reachable(indices: list[int], extra: tuple[np.ndarray, float] | None = None) -> bool:
        pos = [out[i].position for i in indices] + ([extra[0]] if extra else [])
        rad = [out[i].radius for i in indices] + ([extra[1]] if extra else [])
        return robot_can_reach(world_map, robot.position, robot.goal, config.robot_radius,
                               np.array(pos).reshape(-1, 2), np.array(rad))

    if reachable(standing):
        return pedestrians
    kept, blocking = [], []
    for i in standing:
        (kept if reachable(kept, (out[i].position, out[i].radius)) else blocking).append(i)
    path = robot_path(world_map, robot.position, robot.goal, config.robot_radius,
                      np.array([out[i].position for i in kept]).reshape(-1, 2), np.array([out[i].radius for i in kept]))
    crowded = False
    for i in blocking:
        agent = out[i]
        others = [(robot.position, robot.radius), (robot.goal, robot.radius)] + [
            (out[j].position, out[j].radius) for j in range(len(out)) if j != i]
        spot, apart = _open_spot(world_map, config, agent.radius, others, path, rng)
        crowded |= not apart
        out[i] = replace(agent, position=spot, goal=spot.copy(), plan=AgentPlan(waypoints=spot[None].copy()))
    if crowded:  # move the standing agents apart, each kept off the robot's path
        movable = np.array(standing)
        fixed = [robot.position, robot.goal] + [a.position for j, a in enumerate(out) if j not in standing]
        fixed_r = [robot.radius, robot.radius] + [a.radius for j, a in enumerate(out) if j not in standing]
        path_r = config.robot_radius + 2 * DISC_MARGIN - config.start_clearance
        radii = np.array([out[i].radius for i in movable])
        moved = separate_discs(
            world_map, np.array([out[i].position for i in movable]), radii, radii + PATH_MARGIN,
            np.concatenate([np.array(fixed).reshape(-1, 2), path]),
            np.concatenate([np.array(fixed_r), np.full(len(path), max(path_r, 0.0))]), config.start_clearance,
        )
        if moved is None:
            raise PlacementError(
                f"found no spots for {len(standing)} standing pedestrians that leave the robot's way open in "
                f"{describe_config(config)}; use fewer pedestrians or wider corridors"
            )
        for i, q in zip(movable, moved):
            out[i] = replace(out[i], position=q, goal=q.copy(), plan=AgentPlan(waypoints=q[None].copy()))
    return out


def _open_spot(world_map: Map, config: EnvConfig, radius: float, others: list[tuple[np.ndarray, float]],
               path: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
    """A start for a standing agent on a 0.2 m lattice of the map's grid, far enough from the robot's
    ``path`` that it cannot close it and its radius + margin from the walls: drawn from ``rng`` among the
    spots `PREFERRED_GAP` (else ``start_clearance``) from ``others`` (then True), else the spot with the
    largest gap (False)."""
    pos = np.array([p for p, _ in others]).reshape(-1, 2)
    rad = np.array([r for _, r in others])
    from scipy.spatial import cKDTree  # lazy: scipy.spatial takes about half a second to import

    wall = math.ceil((radius + PATH_MARGIN) / 0.05 - 1e-9) * 0.05  # a few cached masks, not one per radius
    cells = np.argwhere(world_map.clearance_mask(wall)[::2, ::2]) * 2
    spots = world_map.cell_centres(cells)
    to_path = cKDTree(path).query(spots)[0]
    spots = spots[to_path > radius + config.robot_radius + 2 * DISC_MARGIN]
    if len(spots) == 0:
        raise PlacementError(
            f"found no spot for a standing pedestrian off the robot's way in {describe_config(config)}; "
            "use fewer pedestrians or wider corridors"
        )
    gap = (np.linalg.norm(spots[:, None] - pos[None], axis=-1) - rad[None] - radius).min(axis=1)
    apart = np.flatnonzero(gap >= max(config.start_clearance, PREFERRED_GAP))
    if len(apart) == 0:
        apart = np.flatnonzero(gap >= config.start_clearance)
    if len(apart):
        return spots[apart[int(rng.integers(len(apart)))]], True
    return spots[int(np.argmax(gap))], False


def _draw_pedestrians(world_map: Map, config: EnvConfig, robot: AgentSpec, pedestrian_controller: str | None,
                      rng: np.random.Generator) -> list[AgentSpec]:
    """The pedestrians of an episode: controllers, radii, starts apart from each other and the robot,
    scripted walkers' plans, goal-driven pedestrians' goals."""
    n = config.pedestrian_number
    names = (
        [pedestrian_controller] * n
        if pedestrian_controller is not None
        else pedestrian_controllers(n, config.pedestrian_policy, rng)
    )
    radii = rng.uniform(config.pedestrian_radius_min, config.pedestrian_radius_max, n)
    headings = rng.uniform(-np.pi, np.pi, n)
    kinds = np.array(names, dtype=object)
    scripted = np.array([name in SCRIPTED_WALKERS for name in names], dtype=bool)
    robot_discs = [(robot.position, robot.radius), (robot.goal, robot.radius)]
    starts = np.zeros((n, 2))
    starts[scripted] = _pedestrian_starts(world_map, radii[scripted], robot_discs, rng,
                                          gap=config.start_clearance, config=config)
    goals = starts.copy()
    driven = np.flatnonzero(~scripted)
    if len(driven):
        starts[driven], goals[driven] = goal_driven_starts_goals(
            world_map, config, radii[driven],
            [(robot.position, robot.radius)] + [(starts[i], float(radii[i])) for i in np.flatnonzero(scripted)],
            [(robot.goal, robot.radius)], rng,
        )
    plans: list[AgentPlan] = [AgentPlan(waypoints=p[None].copy()) for p in starts]
    mean, spread = config.pedestrian_speed, config.pedestrian_speed_spread
    walkers = WalkerPaths(world_map)
    linear = np.flatnonzero(kinds == "linear")
    for i, plan in zip(linear, walkers.linear(starts[linear], radii[linear], mean, rng)):
        plans[i] = plan
    circle = np.flatnonzero(kinds == "circle")
    speeds = mean * rng.uniform(1 - spread, 1 + spread, len(circle))
    for i, plan in zip(circle, walkers.circle(starts[circle], radii[circle], speeds, rng)):
        plans[i] = plan
    cramped = [(i, speed) for i, speed in zip(circle, speeds) if plans[i].circle_radius == 0.0]
    if cramped:  # a circle walker with no room for a circle walks one elsewhere
        _move_circle_walkers(world_map, config, walkers, robot, starts, radii, plans, cramped, rng.spawn(1)[0])
    walk = np.flatnonzero(kinds == "random_walk")
    for i, plan in zip(walk, walkers.random_walk(starts[walk], radii[walk], config, rng)):
        plans[i] = plan
    agents = []
    for i, name in enumerate(names):
        if not scripted[i] and config.initial_heading == "goal":
            headings[i] = _toward(starts[i], goals[i])
        agents.append(
            AgentSpec(
                controller=name,
                position=starts[i],
                heading=float(headings[i]),
                radius=float(radii[i]),
                v_max=(mean * (1 + spread) if name in ("circle", "random_walk") else mean) if scripted[i] else mean,
                max_turn=np.pi if scripted[i] else config.robot_max_turn,
                goal=goals[i],
                plan=plans[i],
            )
        )
    return agents


def _move_circle_walkers(world_map: Map, config: EnvConfig, walkers: WalkerPaths, robot: AgentSpec,
                         starts: np.ndarray, radii: np.ndarray, plans: list[AgentPlan],
                         cramped: list[tuple[int, float]], rng: np.random.Generator, batch: int = 4) -> None:
    """New starts (in place) where a circle fits, for circle walkers whose start had no room for one, each
    `PREFERRED_GAP` (or ``start_clearance``) from every other agent. ``rng`` is a generator of its own (spawned, so the other
    walkers' draws are what they would have been); a walker that finds no such place keeps its start."""
    for i, speed in cramped:
        others = np.concatenate([[robot.position, robot.goal], np.delete(starts, i, axis=0)])
        others_r = np.concatenate([[robot.radius, robot.radius], np.delete(radii, i)])
        for _ in range(16):
            points = world_map.sample_free(rng, batch, float(radii[i]) + PATH_MARGIN)
            gap = (np.linalg.norm(points[:, None] - others[None], axis=-1) - others_r[None] - radii[i]).min(axis=1)
            points = points[gap >= max(config.start_clearance, PREFERRED_GAP)]
            if len(points) == 0:
                continue
            tried = walkers.circle(points, np.full(len(points), radii[i]), np.full(len(points), speed), rng)
            fits = [k for k, plan in enumerate(tried) if plan.circle_radius > 0.0]
            if fits:
                starts[i], plans[i] = points[fits[0]], tried[fits[0]]
                break


def _toward(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def _pedestrian_starts(
    world_map: Map, radii: np.ndarray, taken: list[tuple[np.ndarray, float]], rng: np.random.Generator,
    gap: float = PREFERRED_GAP, config: EnvConfig | None = None,
) -> np.ndarray:
    """Start points of scripted walkers (see `marl_evo.world.placement.pedestrian_starts`)."""
    return pedestrian_starts(world_map, radii, taken, rng, gap, config)
