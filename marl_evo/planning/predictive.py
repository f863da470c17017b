"""``"predictive"`` (a policy spec, `marl_evo.policies.registry`): the oracle's space-time search run on *predicted* pedestrian motion, every step.

The observable counterpart of the oracle navigator (`marl_evo.oracle.navigator`): it sees only what
the sampling MPC sees (the other agents' positions and last velocities, within ``sensing_range``), and
remembers what it saw. Each step it

1. updates its memory of every agent in range: the last two velocities (a turn rate: a circle walker
   keeps its curvature) and the points where the agent was seen to turn back (a linear walker paces
   one segment between two such points), and where each agent seen at the episode's start stood (a
   linear walker's start is one end of its segment);
2. predicts every agent ``horizon`` steps ahead: on a circle where it turns steadily; otherwise
   straight on at its speed, turning back at a remembered turning point ahead on its line and walking
   back towards the other one; otherwise at constant velocity;
3. computes a space-time time-to-go field on a window around the robot (`marl_evo.oracle.reach`:
   cells free of the walls and of the predicted discs, grown by ``margin`` plus ``margin_growth`` per
   step for the prediction's error) over the horizon, with the walls-only distance to go after it
   (its own navigation field to the goal, or the global plan's cost-to-go inside the hierarchical
   navigator: ``wp+predictive``);
4. steers over the field with the robot's own kinematics (`marl_evo.oracle.steer`), checking every
   rolled-out position against the predicted discs.

Options ``turn_rates`` and ``turning_points`` switch the two memories off (constant velocity alone).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from marl_evo.controllers.base import Controller
from marl_evo.controllers.classical import navigation_field
from marl_evo.oracle.reach import UNREACHABLE, move_offsets, move_widths, time_to_go
from marl_evo.oracle.steer import steer
from marl_evo.sensors.tracking import MIN_SPEED, remember, steady_turn, turning_points_ahead
from marl_evo.world.geometry import segment_distance
from marl_evo.world.kinematics import wrap_angle
from marl_evo.world.state import WorldState

__all__ = ["CrowdMemory", "PredictivePlanner", "predict"]

SPEEDS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
TURNS = np.linspace(-1.0, 1.0, 7)


def predict(pos: np.ndarray, vel: np.ndarray, prev_vel: np.ndarray, turns: np.ndarray, n_turns: np.ndarray,
            dt: float, steps: int, turn_rates: bool = True, turning_points: bool = True) -> np.ndarray:
    """Predicted centres [steps + 1, P, 2] of P agents (index 0: now) from their position, last and
    previous velocity [P, 2], remembered turning points [P, 2, 2] (the newest first) and how many of them
    [P]; see the module docstring. All agents at once; speeds and headings by `math.hypot` and
    `math.atan2` one agent at a time, so that the predictions are the same floats as agent by agent."""
    p = len(pos)
    out = np.empty((steps + 1, p, 2))
    out[0] = pos
    if p == 0:
        return out
    speed = np.array([math.hypot(x, y) for x, y in vel.tolist()])
    heading = np.array([math.atan2(y, x) for x, y in vel.tolist()])
    moving = speed >= MIN_SPEED
    out[1:, ~moving] = pos[~moving]
    omega = np.zeros(p)
    if turn_rates:
        prev_speed = np.array([math.hypot(x, y) for x, y in prev_vel.tolist()])
        omega = steady_turn(wrap_angle(heading - np.array([math.atan2(y, x) for x, y in prev_vel.tolist()])),
                            speed, prev_speed)
    k = np.arange(1, steps + 1)
    circle = moving & (np.abs(omega) > 1e-3)
    if circle.any():
        angles = heading[circle][None, :] + omega[circle][None, :] * k[:, None]  # [S, C]
        steps_xy = (speed[circle] * dt)[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], -1)
        out[1:, circle] = pos[circle][None] + np.cumsum(steps_xy, axis=0)
    line = moving & ~circle
    if not line.any():
        return out
    idx = np.flatnonzero(line)
    unit = vel[idx] / speed[idx][:, None]
    s = (speed[idx] * dt)[None, :] * k[:, None]  # [S, L]
    ahead = np.full(len(idx), np.inf)
    if turning_points:  # the nearest remembered turning point ahead on its line
        ahead = turning_points_ahead(pos[idx], unit, turns[idx], n_turns[idx]).min(axis=-1)
    # straight to the turning point, back towards the other one (or as far back), and so on
    has = np.isfinite(ahead)
    straight = pos[idx][None] + s[:, :, None] * unit[None]
    if has.any():
        a, b = turns[idx, 0], turns[idx, 1]
        back = np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])
        leg = np.where((n_turns[idx] >= 2) & (back > np.where(has, ahead, 0.0)), back, 1e9)
        ah = np.where(has, ahead, 0.0)
        first = pos[idx] + ah[:, None] * unit
        t = s - ah[None, :]
        phase = np.mod(np.maximum(t, 0.0), 2.0 * leg[None, :])
        offset = np.where(phase <= leg[None, :], -phase, phase - 2.0 * leg[None, :])
        turned = np.where((t <= 0.0)[:, :, None], straight, first[None] + offset[:, :, None] * unit[None])
        straight = np.where(has[None, :, None], turned, straight)
    out[1:, idx] = straight
    return out


class CrowdMemory:
    """What the `predictive` planner remembers of the crowd, per environment: every seen agent's last two
    velocities and turning points (`marl_evo.sensors.tracking.remember`) and, with ``start_turns``, where
    it stood at the episode's first step; and the predictions made from it (`predict`). The planner
    keeps one, and so does the navigator's crowd guard (`marl_evo.planning.crowd_guard`)."""

    KEYS = ("vel", "prev", "turns", "n_turns", "seen", "step")

    def __init__(self, sensing_range: float = math.inf, start_turns: bool = True) -> None:
        self.sensing_range = float(sensing_range)
        self.start_turns = bool(start_turns)
        self.arrays: dict[str, np.ndarray] | None = None

    def fit(self, state: WorldState) -> dict[str, np.ndarray]:
        """The memory arrays, (re)made empty where the batch's shape changed."""
        e, n = state.pos.shape[:2]
        m = self.arrays
        if m is None or m["vel"].shape[:2] != (e, n):
            m = self.arrays = {"vel": np.zeros((e, n, 2)), "prev": np.zeros((e, n, 2)),
                               "turns": np.zeros((e, n, 2, 2)), "n_turns": np.zeros((e, n), np.int64),
                               "seen": np.zeros((e, n), bool), "step": np.full(e, -1, np.int64)}
        return m

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        """Forget environments ``envs`` (new episodes)."""
        m = self.fit(state)
        envs = np.asarray(envs)
        for key in self.KEYS[:-1]:
            m[key][envs] = 0
        m["step"][envs] = -1

    def observe(self, state: WorldState, e_idx: np.ndarray, me_idx: np.ndarray) -> np.ndarray:
        """Which agents [M, N] each observer (e_idx, me_idx) sees; the memory of each of their environments
        advanced once per step (by its first observer), all environments in one `remember`."""
        m = self.fit(state)
        rows = np.arange(len(e_idx))
        near = state.present[e_idx].copy()
        near[rows, me_idx] = False
        near &= np.hypot(*np.moveaxis(state.pos[e_idx] - state.pos[e_idx, me_idx][:, None], -1, 0)) <= self.sensing_range
        _, first = np.unique(e_idx, return_index=True)
        first = first[m["step"][e_idx[first]] != state.step_count[e_idx[first]]]
        if len(first):
            envs, seen = e_idx[first], near[first]
            m["step"][envs] = state.step_count[envs]
            part = {k: m[k][envs] for k in ("vel", "prev", "turns", "n_turns", "seen")}
            remember(state.pos[envs], state.vel[envs], seen, state.dt[envs][:, None], part["vel"], part["prev"],
                     part["turns"], part["n_turns"], part["seen"])
            if self.start_turns:  # where each agent starts: an end of its walk
                start = (state.step_count[envs] == 0)[:, None] & seen
                part["turns"][..., 0, :] = np.where(start[..., None], state.pos[envs], part["turns"][..., 0, :])
                part["n_turns"][start] = 1
            for k, v in part.items():
                m[k][envs] = v
        return near

    def predict(self, state: WorldState, e_idx: np.ndarray, near: np.ndarray, horizon: int) -> np.ndarray:
        """[M, horizon, N, 2] the predicted centres 1..horizon steps ahead of the agents each observer sees
        (``near`` from `observe`; `predict` over all of them at once, the others far away)."""
        m = self.fit(state)
        out = np.full((len(e_idx), horizon, state.num_agents, 2), 1e6)
        ks, js = np.nonzero(near)
        es = e_idx[ks]
        for dt in np.unique(state.dt[es]):  # one call per step length (one, in practice)
            pick = state.dt[es] == dt
            k, j, e = ks[pick], js[pick], es[pick]
            ahead = predict(state.pos[e, j], m["vel"][e, j], m["prev"][e, j], m["turns"][e, j], m["n_turns"][e, j],
                            float(dt), horizon)
            out[k, :, j] = ahead[1:].transpose(1, 0, 2)
        return out

    def state_dict(self) -> dict[str, np.ndarray]:
        """The memory as plain arrays (exact resume); empty before the first step."""
        return {} if self.arrays is None else {k: self.arrays[k].copy() for k in self.KEYS}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore `state_dict`; a ValueError names what does not fit."""
        if not isinstance(state, dict) or (state and set(state) != set(self.KEYS)):
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"crowd memory has keys {got}; expected {sorted(self.KEYS)}")
        self.arrays = {k: np.array(state[k]) for k in self.KEYS} if state else None


class PredictivePlanner(Controller):
    """Space-time planning on predicted pedestrian motion, replanned every step (module docstring).

    Args:
        horizon: steps the pedestrians are predicted and the field spans.
        resolution: cell side [m] of the field.
        sensing_range: agents farther than this [m] are not seen (inf: every agent, as the MPC).
        margin: clearance [m] the field keeps from a predicted disc at the next step ...
        margin_growth: ... growing by this [m] per step ahead, for the prediction's error.
        step_margin: clearance [m] a steered position keeps from a predicted disc.
        hold, commit: the steering's sequences (see `marl_evo.oracle.steer.steer`).
        turn_rates, turning_points: the two memories of the crowd's history.
        evade: with no safe first action, take the one that keeps the most clearance at the next step
            instead of the first in the steering's order (`marl_evo.oracle.steer.steer`).
        room: clearance [m] from the predicted discs up to which the steering prefers more, among
            sequences of equal steps to the goal.
        reverse_steps: also keep clear, for this many steps, of every moving agent as if it turned back
            now (a pacing walker at an end it has not been seen at, a random walker's new heading);
            0: the prediction alone.
        start_turns: remember where each agent seen at the episode's first step stood as a turning point
            of it (a scripted linear walker paces between its start and a far end, a random walker walks
            its chain out and back to its start): a pacing walker seen to turn back once at its far end
            is then known to pace between the two, instead of being predicted straight on past its start.
    """

    observation = None
    version = 4  # 4: exact turning points (`marl_evo.sensors.tracking`); 3: start_turns; 2: hold 5, evade, room 2 m (1: hold 8, no evade, room 1 m)

    def __init__(self, horizon: int = 20, resolution: float = 0.1, sensing_range: float = math.inf,
                 margin: float = 0.05, margin_growth: float = 0.01, step_margin: float = 0.05,
                 wall_margin: float = 0.02, hold: int = 5, commit: int = 3, turn_rates: bool = True,
                 turning_points: bool = True, field_resolution: float = 0.2, evade: bool = True, room: float = 2.0,
                 reverse_steps: int = 0, start_turns: bool = True) -> None:
        if horizon < 2 + hold:
            raise ValueError(f"predictive: horizon = {horizon} must be at least 2 + hold = {2 + hold}")
        self.horizon = int(horizon)
        self.resolution = float(resolution)
        self.sensing_range = float(sensing_range)
        self.margin = float(margin)
        self.margin_growth = float(margin_growth)
        self.step_margin = float(step_margin)
        self.wall_margin = float(wall_margin)
        self.hold = int(hold)
        self.commit = int(commit)
        self.turn_rates = bool(turn_rates)
        self.turning_points = bool(turning_points)
        self.field_resolution = float(field_resolution)
        self.evade = bool(evade)
        self.room = float(room)
        if not 0 <= int(reverse_steps) <= horizon:
            raise ValueError(f"predictive: reverse_steps = {reverse_steps} must be in [0, horizon = {horizon}]")
        self.reverse_steps = int(reverse_steps)
        self.start_turns = bool(start_turns)
        self.memory = CrowdMemory(self.sensing_range, self.start_turns)
        self._static: dict[tuple[int, int], tuple] = {}
        self._walls: dict[int, tuple] = {}
        self._offsets = move_offsets(move_widths(self.resolution, 0.2, relaxed=False))

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        self.memory.reset(state, envs)
        for e in np.asarray(envs).tolist():
            for key in [k for k in self._static if k[0] == e]:
                del self._static[key]
            self._walls.pop(e, None)

    @property
    def _memory(self) -> dict[str, np.ndarray] | None:
        """The memory's arrays (`CrowdMemory`)."""
        return self.memory.arrays

    def _fit(self, state: WorldState) -> None:
        self.memory.fit(state)

    def _observe(self, state: WorldState, e: int, me: int) -> np.ndarray:
        """Update the memory of environment ``e`` (once per step) and return which agents are seen."""
        return self.memory.observe(state, np.array([e]), np.array([me]))[0]

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None,
            cost_to_go: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """Actions of the masked agents; ``cost_to_go`` as the sampling MPC's (the navigator's plan)."""
        self._fit(state)
        actions = np.zeros(state.pos.shape)
        e_idx, n_idx = np.nonzero(mask)
        for k, (e, n) in enumerate(zip(e_idx.tolist(), n_idx.tolist())):
            plan = None if cost_to_go is None else _one(cost_to_go, k, len(e_idx))
            actions[e, n] = self._act_one(state, e, n, plan)
        return actions

    def _act_one(self, state: WorldState, e: int, n: int, plan: Callable | None) -> np.ndarray:
        m = self._memory
        seen = self._observe(state, e, n)
        idx = np.flatnonzero(seen)
        dt = float(state.dt[e])
        others = predict(state.pos[e, idx], m["vel"][e, idx], m["prev"][e, idx], m["turns"][e, idx],
                         m["n_turns"][e, idx], dt, self.horizon, self.turn_rates, self.turning_points)
        ped_r = state.radius[e, idx]
        if self.reverse_steps:
            others, ped_r = self._with_reversals(others, ped_r, m["vel"][e, idx], dt)
        radius = float(state.radius[e, n])
        v_max = float(state.v_max[e, n])
        step_len = v_max * dt
        # the window and its cells
        h = self.resolution
        reach = self.horizon * step_len + radius + 0.5
        px, py = float(state.pos[e, n, 0]), float(state.pos[e, n, 1])
        x0 = math.floor((px - reach) / h) * h
        y0 = math.floor((py - reach) / h) * h
        size = int(math.ceil(2 * reach / h)) + 1
        xs = x0 + (np.arange(size) + 0.5) * h
        ys = y0 + (np.arange(size) + 0.5) * h
        cells = np.stack(np.meshgrid(xs, ys), -1).reshape(1, -1, 2)
        walls = state.walls[e, : state.n_walls[e]]
        free = self._free_window(state, e, radius, reach, x0, y0, size)
        goal = state.goal[e, n]
        goal_cells = np.hypot(xs[None, :] - goal[0], ys[:, None] - goal[1]) <= 0.3
        if plan is not None:  # the plan's cost-to-go on every third cell (it varies slowly), spread to the rest
            pick = np.minimum(np.arange(0, size, 3) + 1, size - 1)
            coarse = cells[0].reshape(size, size, 2)[np.ix_(pick, pick)]
            cost = plan(coarse.reshape(-1, 2)).reshape(len(pick), len(pick))
            spread = np.arange(size) // 3
            to_go = cost[np.ix_(spread, spread)].ravel() / step_len
        else:
            to_go = self._static_to_go(state, e, n, cells[0], step_len)
        terminal = np.where(free.ravel(), np.minimum(np.ceil(to_go), 30000), UNREACHABLE).astype(np.int16)
        terminal = terminal.reshape(size, size)
        grow = self.margin + self.margin_growth * np.arange(self.horizon + 1)
        thresh = np.ascontiguousarray(radius + ped_r[None, :] + grow[:, None])
        field = np.empty((self.horizon + 1, size, size), np.int16)
        time_to_go(free, goal_cells, np.ascontiguousarray(others), thresh, x0, y0, h,
                   _offsets_for(h, step_len, self._offsets), terminal, field, px, py, step_len)
        speed, turn, _ = steer(px, py, float(state.heading[e, n]), v_max, float(state.max_turn[e, n]), radius, dt,
                               SPEEDS, TURNS, self.hold, np.ascontiguousarray(others[: 3 + self.hold]),
                               np.ascontiguousarray(ped_r, dtype=np.float64),
                               np.maximum(grow[: 3 + self.hold], self.step_margin),
                               np.ascontiguousarray(walls), self.wall_margin, float(goal[0]), float(goal[1]), 0.3,
                               field, 0, terminal, x0, y0, h, self.room, self.commit, self.evade)
        return np.array([speed, turn])

    def _with_reversals(self, others: np.ndarray, ped_r: np.ndarray, vel: np.ndarray,
                        dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The predicted centres [steps + 1, P, 2] and radii [P] with one more disc per moving agent: where
        it would be had it turned back now, for ``reverse_steps`` steps (then far away: no disc)."""
        moving = np.hypot(vel[:, 0], vel[:, 1]) >= MIN_SPEED
        if not moving.any():
            return others, ped_r
        steps = np.arange(others.shape[0])[:, None, None]
        back = others[0][None, moving] - vel[None, moving] * dt * steps
        back[self.reverse_steps + 1 :] = 1e6
        return np.concatenate([others, back], axis=1), np.concatenate([ped_r, ped_r[moving]])

    def _free_window(self, state: WorldState, e: int, radius: float, reach: float, x0: float, y0: float,
                     size: int) -> np.ndarray:
        """[size, size] cells of the window at (x0, y0) that keep ``wall_margin`` from the walls, read from
        the environment's wall-distance grid (one per episode, on the same lattice of cell side h)."""
        h = self.resolution
        walls = state.walls[e, : state.n_walls[e]]
        if len(walls) == 0:
            return np.ones((size, size), bool)
        hit = self._walls.get(e)
        if hit is None or hit[0] != state.key[e]:
            lo = walls.reshape(-1, 2).min(axis=0) - reach - 2 * h
            hi = walls.reshape(-1, 2).max(axis=0) + reach + 2 * h
            gx0 = math.floor(lo[0] / h) * h
            gy0 = math.floor(lo[1] / h) * h
            wid = int(math.ceil((hi[0] - gx0) / h))
            hgt = int(math.ceil((hi[1] - gy0) / h))
            xs = gx0 + (np.arange(wid) + 0.5) * h
            ys = gy0 + (np.arange(hgt) + 0.5) * h
            d, _ = segment_distance(np.stack(np.meshgrid(xs, ys), -1).reshape(1, -1, 2), walls[None],
                                    np.array([len(walls)]))
            hit = (state.key[e], gx0, gy0, d.reshape(hgt, wid))
            self._walls[e] = hit
        _, gx0, gy0, dist = hit
        c0 = int(round((x0 - gx0) / h))
        r0 = int(round((y0 - gy0) / h))
        out = np.ones((size, size), bool)  # beyond the grid: far from every wall
        rs = slice(max(r0, 0), min(r0 + size, dist.shape[0]))
        cs = slice(max(c0, 0), min(c0 + size, dist.shape[1]))
        out[rs.start - r0 : rs.stop - r0, cs.start - c0 : cs.stop - c0] = dist[rs, cs] >= radius + self.wall_margin
        return out

    def _static_to_go(self, state: WorldState, e: int, n: int, points: np.ndarray, step_len: float) -> np.ndarray:
        """The walls-only distance to the goal at ``points`` [k, 2], in steps (the MPC's navigation field)."""
        key = (e, n)
        goal = tuple(state.goal[e, n].tolist())
        hit = self._static.get(key)
        if hit is None or hit[0] != goal or hit[1] != state.key[e]:
            walls = state.walls[e, : state.n_walls[e]]
            field, origin, res = navigation_field(walls, state.goal[e, n], float(state.radius[e, n]),
                                                  self.field_resolution, wall_cost=0.0)
            hit = (goal, state.key[e], field, origin, res)
            self._static[key] = hit
        _, _, field, (fx, fy), res = hit
        hgt, wid = field.shape
        gx = (points[:, 0] - fx) / res - 0.5
        gy = (points[:, 1] - fy) / res - 0.5
        cx = np.clip(np.round(gx), 0, wid - 1).astype(np.int64)
        cy = np.clip(np.round(gy), 0, hgt - 1).astype(np.int64)
        outside = res * np.hypot(gx - cx, gy - cy)
        return (field[cy, cx] + outside) / step_len


def _offsets_for(h: float, step_len: float, default: np.ndarray) -> np.ndarray:
    if abs(step_len - 0.2) < 1e-12:
        return default
    return move_offsets(move_widths(h, step_len, relaxed=False))


def _one(cost_to_go: Callable[[np.ndarray], np.ndarray], k: int, m: int) -> Callable[[np.ndarray], np.ndarray]:
    """The cost-to-go of masked agent ``k`` (of ``m``) alone: points [q, 2] -> [q]."""

    def one(points: np.ndarray) -> np.ndarray:
        batch = np.zeros((m, 1, len(points), 2))
        batch[k, 0] = points
        return np.asarray(cost_to_go(batch))[k, 0]

    return one
