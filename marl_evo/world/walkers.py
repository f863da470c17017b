"""Scripted walkers' plans: the `AgentPlan` data a scripted controller follows, which controllers
follow one (`SCRIPTED_WALKERS`), and `WalkerPaths`, which draws walkable plans in a map.

Both the episode generator (`marl_evo.world.scenario`) and the hidden walkers that step out of walls
(`marl_evo.world.stepping_out`) build walkers from these.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from marl_evo.config import EnvConfig
from marl_evo.maps import Map
from marl_evo.world.geometry import sweep_discs
from marl_evo.world.placement import PATH_MARGIN
from marl_evo.world.state import MAX_WAYPOINTS

SCRIPTED_WALKERS = frozenset({"static", "linear", "circle", "random_walk"})
"""Controllers that follow a drawn plan; every other controller gets a goal of its own."""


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
