"""Classical model-based controllers: a sampling MPC for the robot and the social force model.

Both drive any agents of a batch (the robot or pedestrians), read the world state directly
(``observation = None``) and return actions in the common action space (speed, heading change).

* ``"mpc"`` (`SamplingMPC`): a dynamic-window / sampling model-predictive controller. At each step it
  rolls out a fixed set of constant (speed, turn) arcs of the unicycle for ``horizon`` steps, predicts
  every other agent at constant velocity, and picks the arc with the lowest cost: the geodesic
  distance to the goal at the arc's best point (a navigation function: Dijkstra on a grid of the
  agent's map, inflated by its radius, computed once per episode), plus penalties for predicted
  clearance to other agents below ``safe_distance`` and to walls below ``wall_margin``. The
  navigation function lets it find its way through rooms and corridors without a separate planner;
  a planner can hand it a cost-to-go of its own instead (``act(..., cost_to_go=...)``: the
  hierarchical navigator's global plan), and say which agents stand still (``standing=...``): those
  are kept only ``standing_distance`` away, as they will not step into the arc.
* ``"social_force"`` (`SocialForce`): Helbing and Molnar's social force model, reactive: a drive
  towards the goal at the preferred speed with relaxation time ``tau``, exponential repulsion from
  other agents (anisotropic: stronger from those ahead) and from the nearest wall. It heads straight
  for its goal (no global plan), so in a room map it slides along walls rather than routing around them.

Agents driven by either get a goal of their own (see `marl_evo.world.scenario.build_scenario`); like
every goal-driven agent they stop on reaching it.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np
from numba import njit

from marl_evo.controllers.base import Controller, register_controller
from marl_evo.world.geometry import segment_distance
from marl_evo.world.kinematics import velocity_to_action
from marl_evo.world.state import WorldState

__all__ = ["SamplingMPC", "SocialForce", "navigation_field"]


# ------------------------------------------------------------------------------ navigation function
@njit(cache=True)
def _dijkstra8(step_cost, free, goal_r, goal_c, res):
    """Geodesic distances [H, W] from a goal cell over 8-connected free cells; a move costs its length
    times the mean ``step_cost`` of its two cells (no corner cutting past blocked cells)."""
    h, w = free.shape
    dist = np.full((h, w), np.inf)
    dist[goal_r, goal_c] = 0.0
    heap = [(0.0, goal_r * w + goal_c)]
    diag = res * math.sqrt(2.0)
    while len(heap) > 0:
        d, idx = heapq.heappop(heap)
        r = idx // w
        c = idx - r * w
        if d > dist[r, c]:
            continue
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr = r + dr
                cc = c + dc
                if rr < 0 or rr >= h or cc < 0 or cc >= w or not free[rr, cc]:
                    continue
                if dr != 0 and dc != 0 and (not free[r + dr, c] or not free[r, c + dc]):
                    continue
                length = diag if (dr != 0 and dc != 0) else res
                nd = d + length * 0.5 * (step_cost[r, c] + step_cost[rr, cc])
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, rr * w + cc))
    return dist


def navigation_field(
    walls: np.ndarray, goal: np.ndarray, radius: float, resolution: float = 0.2, wall_cost: float = 2.0,
    wall_scale: float = 0.3,
) -> tuple[np.ndarray, tuple[float, float], float]:
    """(field [H, W], (x0, y0), resolution): geodesic distance [m, weighted] to ``goal`` over the cells
    whose centre keeps ``radius`` from every wall segment of ``walls`` [K, 4]; cells close to walls cost
    up to ``1 + wall_cost`` per metre. Cells the goal cannot be reached from get the largest reachable
    value plus the straight distance to the goal, so that the field stays finite and still points home."""
    goal = np.asarray(goal, dtype=np.float64)
    if len(walls) == 0:
        pts = goal[None]
    else:
        pts = np.concatenate([walls[:, :2], walls[:, 2:], goal[None]])
    lo = pts.min(axis=0) - 1.0
    hi = pts.max(axis=0) + 1.0
    w = math.ceil((hi[0] - lo[0]) / resolution)
    h = math.ceil((hi[1] - lo[1]) / resolution)
    xs = lo[0] + (np.arange(w) + 0.5) * resolution
    ys = lo[1] + (np.arange(h) + 0.5) * resolution
    cells = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(1, -1, 2)
    if len(walls):
        d, _ = segment_distance(cells, walls[None], np.array([len(walls)]))
        d = d.reshape(h, w)
    else:
        d = np.full((h, w), np.inf)
    clearance = d - radius
    free = clearance >= 0.0
    cost = 1.0 + wall_cost * np.exp(-np.maximum(clearance, 0.0) / wall_scale)
    gc = int(np.clip((goal[0] - lo[0]) / resolution, 0, w - 1))
    gr = int(np.clip((goal[1] - lo[1]) / resolution, 0, h - 1))
    if not free[gr, gc]:  # a goal hard by a wall: start the search from the nearest free cell
        rr, cc = np.nonzero(free)
        if len(rr):
            k = int(np.argmin((rr - gr) ** 2 + (cc - gc) ** 2))
            gr, gc = int(rr[k]), int(cc[k])
    field = _dijkstra8(cost, free, gr, gc, resolution)
    reachable = np.isfinite(field)
    top = float(field[reachable].max()) if reachable.any() else 0.0
    straight = np.hypot(cells[0, :, 0] - goal[0], cells[0, :, 1] - goal[1]).reshape(h, w)
    field = np.where(reachable, field, top + straight)
    return field, (float(lo[0]), float(lo[1])), float(resolution)


def disc_segments(centres: np.ndarray, radii: np.ndarray, sides: int = 8) -> np.ndarray:
    """Wall segments [k * sides, 4]: a regular polygon around each disc (centres [k, 2], radii [k]) that
    holds the disc, so that a field or planner keeping a radius from walls keeps it from the discs."""
    a = 2.0 * np.pi * np.arange(sides + 1) / sides
    outer = np.asarray(radii, dtype=np.float64)[:, None] / math.cos(math.pi / sides)
    x = centres[:, 0:1] + outer * np.cos(a)
    y = centres[:, 1:2] + outer * np.sin(a)
    return np.stack([x[:, :-1], y[:, :-1], x[:, 1:], y[:, 1:]], axis=-1).reshape(-1, 4)


class _FieldStore:
    """Navigation fields of many agents in one flat array, for vectorised bilinear look-ups."""

    def __init__(self) -> None:
        self.fields: dict[tuple[int, int], tuple[np.uint64, tuple, np.ndarray, tuple[float, float], float]] = {}
        self.slot = None
        self._flat = np.zeros(0)
        self._meta = np.zeros((0, 6))  # offset, height, width, x0, y0, res
        self._dirty = True

    def invalidate(self, envs: np.ndarray) -> None:
        gone = {int(e) for e in envs}
        for key in [k for k in self.fields if k[0] in gone]:
            del self.fields[key]
        self._dirty = True

    def ensure(
        self, state: WorldState, e_idx: np.ndarray, n_idx: np.ndarray, resolution: float,
        standing: np.ndarray | None = None,
    ) -> np.ndarray:
        """Slot numbers [M] of the agents' fields, computing the missing ones (at episode starts only, and
        where ``standing`` [E, N] is given, when the standing agents of the environment change: their
        discs are walls of the field)."""
        for e, n in zip(e_idx.tolist(), n_idx.tolist()):
            goal = tuple(state.goal[e, n].tolist())
            discs = ()
            if standing is not None:
                idx = np.flatnonzero(standing[e])
                discs = tuple(np.round(np.concatenate([state.pos[e, idx].ravel(), idx]), 2).tolist())
            goal_key = goal + discs
            hit = self.fields.get((e, n))
            if hit is not None and hit[0] == state.key[e] and hit[1] == goal_key:
                continue
            walls = state.walls[e, : state.n_walls[e]]
            if discs:
                walls = np.concatenate([walls, disc_segments(state.pos[e, idx], state.radius[e, idx])])
            goal = goal_key
            field, origin, res = navigation_field(walls, state.goal[e, n], float(state.radius[e, n]), resolution)
            self.fields[(e, n)] = (state.key[e], goal, field, origin, res)
            self._dirty = True
        if self._dirty:
            keys = sorted(self.fields)
            self._index = {k: i for i, k in enumerate(keys)}
            sizes = [self.fields[k][2].size for k in keys]
            offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]) if keys else np.zeros(0)
            self._flat = np.concatenate([self.fields[k][2].ravel() for k in keys]) if keys else np.zeros(0)
            self._meta = np.array(
                [[offsets[i], *self.fields[k][2].shape, *self.fields[k][3], self.fields[k][4]] for i, k in enumerate(keys)]
            ).reshape(-1, 6)
            self._dirty = False
        return np.array([self._index[(e, n)] for e, n in zip(e_idx.tolist(), n_idx.tolist())], dtype=np.int64)

    def lookup(self, slots: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Bilinear field values at ``points`` [M, ..., 2] for the agents' ``slots`` [M]. Beyond the grid
        (which spans the walls and the goal; the plane outside is free) a point gets the value at the
        grid's edge plus its straight distance to that edge, so that the field still points home."""
        meta = self._meta[slots]
        extra = (1,) * (points.ndim - 2)
        off, h, w, x0, y0, res = (meta[:, i].reshape(-1, *extra) for i in range(6))
        gx = (points[..., 0] - x0) / res - 0.5
        gy = (points[..., 1] - y0) / res - 0.5
        fx = np.clip(gx, 0.0, w - 1.000001)
        fy = np.clip(gy, 0.0, h - 1.000001)
        outside = res * np.hypot(gx - fx, gy - fy)
        c0 = np.floor(fx)
        r0 = np.floor(fy)
        tx, ty = fx - c0, fy - r0
        c1 = np.minimum(c0 + 1, w - 1)
        r1 = np.minimum(r0 + 1, h - 1)
        f = self._flat

        def at(r, c):
            return f[(off + r * w + c).astype(np.int64)]

        return (at(r0, c0) * (1 - tx) * (1 - ty) + at(r0, c1) * tx * (1 - ty)
                + at(r1, c0) * (1 - tx) * ty + at(r1, c1) * tx * ty) + outside


# ------------------------------------------------------------------------------------ sampling MPC
@register_controller("mpc")
class SamplingMPC(Controller):
    """Sampling model-predictive control over constant (speed, turn) arcs; see the module docstring.

    Args:
        horizon: steps each candidate arc is rolled out for.
        speeds: candidate speeds as fractions of the agent's preferred speed.
        turns: number of candidate heading changes, evenly spaced in [-max_turn, max_turn].
        safe_distance: clearance [m] to other agents below which an arc is penalised (PerfScore: 0.3).
        wall_margin: clearance [m] to walls below which an arc is penalised; touching a wall is ruled out.
        resolution: cell side [m] of the navigation function.
        standing_distance: the safe distance [m] to agents a caller says stand still (``act(...,
            standing=...)``); they are predicted exactly, so a narrow gap between them can be taken.
    """

    observation = None

    def __init__(
        self,
        horizon: int = 6,
        speeds: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0),
        turns: int = 7,
        safe_distance: float = 0.5,
        wall_margin: float = 0.25,
        resolution: float = 0.2,
        pedestrian_weight: float = 4.0,
        collision_cost: float = 20.0,
        wall_weight: float = 10.0,
        discount: float = 0.85,
        standing_distance: float = 0.1,
    ) -> None:
        if horizon < 1 or turns < 1 or not speeds:
            raise ValueError("mpc: horizon and turns must be >= 1 and speeds non-empty")
        self.horizon = int(horizon)
        self.speeds = np.asarray(speeds, dtype=np.float64)
        self.turn_fractions = np.linspace(-1.0, 1.0, turns) if turns > 1 else np.zeros(1)
        self.safe_distance = float(safe_distance)
        self.wall_margin = float(wall_margin)
        self.resolution = float(resolution)
        self.pedestrian_weight = float(pedestrian_weight)
        self.collision_cost = float(collision_cost)
        self.wall_weight = float(wall_weight)
        self.discount = float(discount)
        self.standing_distance = float(standing_distance)
        self._fields = _FieldStore()

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        self._fields.invalidate(np.asarray(envs))

    def act(
        self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None,
        cost_to_go: Callable[[np.ndarray], np.ndarray] | None = None,
        standing: np.ndarray | None = None,
    ) -> np.ndarray:
        """Actions of the masked agents. ``cost_to_go`` maps arc points [M, A, H, 2] of the masked agents
        (``np.nonzero`` order) to their cost-to-go [M, A, H]: a global plan from a planner (such as the
        hierarchical navigator's) used instead of the navigation field; None: the navigation field.
        ``standing`` [E, N] bool: agents known to stand still, kept ``standing_distance`` away (None:
        every agent ``safe_distance``)."""
        actions = np.zeros(state.pos.shape)
        e_idx, n_idx = np.nonzero(mask)
        m = len(e_idx)
        if m == 0:
            return actions
        # agents among standing ones: those are walls of the navigation field, which replaces any plan
        among = np.zeros(m, bool) if standing is None else standing[e_idx].any(axis=1)
        if among.any():
            slots = self._fields.ensure(state, e_idx, n_idx, self.resolution, standing)
        else:
            slots = None if cost_to_go is not None else self._fields.ensure(state, e_idx, n_idx, self.resolution)
        speed_f, turn_f = np.meshgrid(self.speeds, self.turn_fractions, indexing="ij")
        speed_f, turn_f = speed_f.ravel(), turn_f.ravel()  # [A]
        a = len(speed_f)
        hzn = self.horizon
        dt = state.dt[e_idx][:, None, None]  # [M, 1, 1]
        v = state.v_max[e_idx, n_idx][:, None] * speed_f[None, :]  # [M, A]
        turn = state.max_turn[e_idx, n_idx][:, None] * turn_f[None, :]
        t = np.arange(1, hzn + 1, dtype=np.float64)[None, None, :]  # [1, 1, H]
        heading = state.heading[e_idx, n_idx][:, None, None] + turn[..., None] * t  # [M, A, H]
        step = (v[..., None] * dt)  # [M, A, 1]
        dx = np.cumsum(step * np.cos(heading), axis=2)
        dy = np.cumsum(step * np.sin(heading), axis=2)
        pos = state.pos[e_idx, n_idx]
        px = pos[:, 0, None, None] + dx
        py = pos[:, 1, None, None] + dy
        points = np.stack([px, py], axis=-1)  # [M, A, H, 2]
        weights = self.discount ** (t - 1)  # [1, 1, H]

        # goal: the best geodesic distance along the arc (arcs through the goal score zero), tie-broken
        # by the distance at the arc's end
        if cost_to_go is None or among.all():
            field = self._fields.lookup(slots, points)  # [M, A, H]
        elif among.any():
            field = np.where(among[:, None, None], self._fields.lookup(slots, points), cost_to_go(points))
        else:
            field = cost_to_go(points)
        cost = field.min(axis=2) + 0.05 * field[..., -1]

        # walls: exact clearance of every arc point; contact is ruled out
        walls_e = state.walls[e_idx]
        nw = state.n_walls[e_idx]
        wd, _ = segment_distance(points.reshape(m, a * hzn, 2), walls_e, nw)
        wall_clear = wd.reshape(m, a, hzn) - state.radius[e_idx, n_idx][:, None, None]
        short = np.maximum(self.wall_margin - wall_clear, 0.0)
        cost = cost + self.wall_weight * (weights * short**2).sum(axis=2)
        cost = cost + np.where((wall_clear < 0.02).any(axis=2), 1e3, 0.0)

        # other agents at constant velocity
        others_pos = state.pos[e_idx]  # [M, N, 2]
        others_vel = np.where(state.finished[e_idx][..., None], 0.0, state.vel[e_idx])
        pred = others_pos[:, None, :, :] + others_vel[:, None, :, :] * (t[0, 0][:, None, None] * dt[:, :, :, None])
        # pred: [M, H, N, 2]
        gap_x = points[:, :, :, None, 0] - pred[:, None, :, :, 0]  # [M, A, H, N]
        gap_y = points[:, :, :, None, 1] - pred[:, None, :, :, 1]
        radii = state.radius[e_idx]  # [M, N]
        clr = np.hypot(gap_x, gap_y) - (radii[:, None, None, :] + state.radius[e_idx, n_idx][:, None, None, None])
        other = state.present[e_idx].copy()
        other[np.arange(m), n_idx] = False
        clr = np.where(other[:, None, None, :], clr, np.inf)
        if standing is None:
            near = np.maximum(self.safe_distance - clr, 0.0)
        else:
            safe = np.where(standing[e_idx], self.standing_distance, self.safe_distance)  # [M, N]
            near = np.maximum(safe[:, None, None, :] - clr, 0.0)
        ped = (near**2).sum(axis=3) * self.pedestrian_weight + (clr < 0.0).sum(axis=3) * self.collision_cost
        cost = cost + (weights * ped).sum(axis=2)

        best = np.argmin(cost, axis=1)
        rows = np.arange(m)
        actions[e_idx, n_idx, 0] = v[rows, best]
        actions[e_idx, n_idx, 1] = turn[rows, best]
        return actions


# ----------------------------------------------------------------------------------- social force
@register_controller("social_force")
class SocialForce(Controller):
    """Helbing and Molnar's social force model (reactive; straight to the goal); see the module docstring.

    Args:
        tau: relaxation time [s] towards the desired velocity.
        agent_strength, agent_range: repulsion A [m/s^2] and range B [m] between agents.
        anisotropy: weight (lambda) of agents behind relative to those ahead.
        wall_strength, wall_range: repulsion from the nearest wall.
    """

    observation = None

    def __init__(
        self,
        tau: float = 0.5,
        agent_strength: float = 2.1,
        agent_range: float = 0.3,
        anisotropy: float = 0.35,
        wall_strength: float = 5.0,
        wall_range: float = 0.2,
    ) -> None:
        self.tau = float(tau)
        self.agent_strength = float(agent_strength)
        self.agent_range = float(agent_range)
        self.anisotropy = float(anisotropy)
        self.wall_strength = float(wall_strength)
        self.wall_range = float(wall_range)

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        if not mask.any():
            return np.zeros(state.pos.shape)
        gap = state.goal - state.pos
        dist = np.hypot(gap[..., 0], gap[..., 1])
        desired_speed = np.minimum(state.v_max, dist / state.dt[:, None])
        e = gap / np.maximum(dist, 1e-12)[..., None]
        force = (desired_speed[..., None] * e - state.vel) / self.tau

        rel = state.pos[:, :, None, :] - state.pos[:, None, :, :]  # [E, N, N, 2]: from j to i
        centre = np.hypot(rel[..., 0], rel[..., 1])
        n_ij = rel / np.maximum(centre, 1e-9)[..., None]
        surface = state.pair_clearance  # centre distance - both radii; inf for self and absent agents
        with np.errstate(over="ignore"):
            magnitude = self.agent_strength * np.exp(-surface / self.agent_range)
        cos_phi = -(n_ij * e[:, :, None, :]).sum(axis=-1)  # the other agent ahead: cos_phi = 1
        magnitude = magnitude * (self.anisotropy + (1 - self.anisotropy) * (1 + cos_phi) / 2)
        magnitude = np.where(np.isfinite(surface), magnitude, 0.0)
        force = force + (magnitude[..., None] * n_ij).sum(axis=2)

        wd, nearest = segment_distance(state.pos, state.walls, state.n_walls)
        has_wall = np.isfinite(wd)
        away = np.where(has_wall[..., None], state.pos - np.nan_to_num(nearest), 0.0)
        away = away / np.maximum(np.hypot(away[..., 0], away[..., 1]), 1e-9)[..., None]
        with np.errstate(over="ignore"):
            wall_mag = np.where(has_wall, self.wall_strength * np.exp((state.radius - np.where(has_wall, wd, 0.0)) / self.wall_range), 0.0)
        force = force + wall_mag[..., None] * away

        velocity = state.vel + force * state.dt[:, None, None]
        speed = np.hypot(velocity[..., 0], velocity[..., 1])
        velocity = velocity * (np.minimum(1.0, state.v_max / np.maximum(speed, 1e-12)))[..., None]
        return velocity_to_action(state, np.where(mask[..., None], velocity, 0.0))
