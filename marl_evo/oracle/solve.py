"""Whether one episode can be solved, with a certified lower bound and a proven upper bound.

The robot of the ceiling is a holonomic disc of the robot's radius and top speed that knows the
pedestrians' future (`marl_evo.oracle.future`); it is an upper bound for every navigator: a real robot
turns at a limited rate and does not know the future, and the scripted walkers do not react to it.
Both bounds search space-time on a grid of ``resolution`` metres (`marl_evo.oracle.reach`):

* **certified** (a lower bound): the robot leaves its exact start for cell centres and moves between
  centres at most one step's travel apart; a centre must keep ``sqrt((r + 1e-5)^2 + (L / 2)^2)`` from
  every wall (L = top speed x dt: no straight step between two such centres can touch a corner), at
  least r + r_j + 1e-6 from pedestrian j at that step (the simulator's rule: clearance < 0 is a
  collision, checked at the end of each step), and be within the goal tolerance to arrive. The first
  move from the start is checked with the simulator's own wall sweep. Every path it returns is a
  trajectory the simulator accepts, without a collision.
* **proven** (an upper bound): a cell stands for its whole square: clearances and the goal tolerance
  are relaxed by half the cell's diagonal, and a move joins any two squares at most one step's travel
  apart. Every collision-free trajectory stays inside its reachable sets, so "not reachable" proves
  that no navigator can succeed.

Where they differ the grid is refined (halved) up to ``refine`` times; what stays apart is undecided.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from marl_evo.oracle.future import PedestrianFuture
from marl_evo.oracle.reach import move_widths, reach_search
from marl_evo.world.geometry import segment_distance, sweep_discs

CORNER_SKIN = 1e-5
"""Extra clearance [m] of a certified cell centre beyond the robot radius (above the sweep's 1e-6 skin)."""
PEDESTRIAN_SKIN = 1e-6
"""Extra clearance [m] of a certified cell centre from a pedestrian (above rounding)."""
GOAL_SKIN = 1e-9

CAUSES = ("route too long", "start boxed in", "crowd impassable in time")
"""Why a proven-unsolvable episode is unsolvable: even the walls alone rule it out in the time limit;
the robot has nowhere left to stand at some step; or it can stand somewhere at every step but the crowd
never lets it through to the goal in time."""


@dataclass(frozen=True)
class Problem:
    """One episode as the oracle sees it: the robot's disc, limits and goal, the walls, the future."""

    start: np.ndarray  # [2]
    goal: np.ndarray  # [2]
    radius: float
    speed: float  # top speed [m/s]
    dt: float
    tolerance: float  # goal tolerance [m]
    max_steps: int
    walls: np.ndarray  # [K, 4]
    bounds: tuple[float, float, float, float] | None  # the map's box (None: an open plane)
    future: PedestrianFuture

    @property
    def step_len(self) -> float:
        return self.speed * self.dt


@dataclass(frozen=True)
class Bound:
    """One search's answer: the earliest arrival step (None: not reached) and, for the certified
    search when asked, the path (the start, then one point per step to the arrival)."""

    arrival: int | None
    extinct: bool  # the reachable set emptied before the time limit
    path: np.ndarray | None = None


@dataclass(frozen=True)
class Grid:
    x0: float
    y0: float
    h: float
    shape: tuple[int, int]

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        H, W = self.shape
        return self.x0 + (np.arange(W) + 0.5) * self.h, self.y0 + (np.arange(H) + 0.5) * self.h

    def cell(self, p: np.ndarray) -> tuple[int, int]:
        x = int(math.floor((p[0] - self.x0) / self.h))
        y = int(math.floor((p[1] - self.y0) / self.h))
        return min(max(y, 0), self.shape[0] - 1), min(max(x, 0), self.shape[1] - 1)


def make_grid(problem: Problem, h: float, t0: int = 0) -> Grid:
    """A grid over every point a trajectory from the start can visit and still reach the goal in time
    (an ellipse with foci start and goal), cut to the map's box; one cell of margin all round."""
    reach = problem.step_len * (problem.max_steps - t0) + problem.tolerance + 2 * h
    mid = 0.5 * (problem.start + problem.goal)
    lo = mid - 0.5 * reach - h
    hi = mid + 0.5 * reach + h
    if problem.bounds is not None:
        b = problem.bounds
        lo = np.maximum(lo, [b[0] - h, b[1] - h])
        hi = np.minimum(hi, [b[2] + h, b[3] + h])
    lo = np.minimum(lo, np.minimum(problem.start, problem.goal) - h)
    hi = np.maximum(hi, np.maximum(problem.start, problem.goal) + h)
    # snap the origin to a multiple of h so that grids of the same h share cell centres
    x0 = math.floor(lo[0] / h) * h
    y0 = math.floor(lo[1] / h) * h
    W = int(math.ceil((hi[0] - x0) / h))
    H = int(math.ceil((hi[1] - y0) / h))
    return Grid(x0, y0, h, (H, W))


def wall_distance(problem: Problem, grid: Grid) -> np.ndarray:
    """Exact distance [H, W] from every cell centre to the nearest wall segment (inf with none)."""
    xs, ys = grid.centres()
    H, W = grid.shape
    if len(problem.walls) == 0:
        return np.full((H, W), np.inf)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(1, -1, 2)
    dist, _ = segment_distance(pts, problem.walls[None], np.array([len(problem.walls)]))
    return dist.reshape(H, W)


def _goal_distance(problem: Problem, grid: Grid) -> np.ndarray:
    xs, ys = grid.centres()
    return np.hypot(xs[None, :] - problem.goal[0], ys[:, None] - problem.goal[1])


def search(
    problem: Problem,
    h: float,
    *,
    certified: bool,
    pedestrians: bool = True,
    t0: int = 0,
    keep_path: bool = False,
    prune: bool = True,
    walls: np.ndarray | None = None,
    grid: Grid | None = None,
) -> Bound:
    """One bound at cell side ``h`` from ``problem.start`` at step ``t0``. ``prune``: drop cells from which
    the goal is out of reach in the time left (the answer is the same; without it the reachable set
    empties only when the robot has nowhere left to stand). ``walls``: the cells' wall distances on
    ``grid`` if already computed."""
    grid = grid or make_grid(problem, h, t0)
    d_wall = wall_distance(problem, grid) if walls is None else walls
    r, L, half = problem.radius, problem.step_len, h * math.sqrt(0.5)
    fut = problem.future
    ped_pos = fut.positions if pedestrians else np.zeros((fut.positions.shape[0], 0, 2))
    ped_r = fut.radius if pedestrians else np.zeros(0)
    goal_d = _goal_distance(problem, grid)
    if certified:
        free = d_wall >= math.sqrt((r + CORNER_SKIN) ** 2 + (0.5 * L) ** 2)
        thresh = r + ped_r + PEDESTRIAN_SKIN
        goal_cells = goal_d <= problem.tolerance - GOAL_SKIN
        first = _first_moves(problem, grid, free)
        sy = sx = -1
        start_slack, goal_slack = math.inf, problem.tolerance
    else:
        free = d_wall + half >= r
        thresh = r + ped_r - half
        goal_cells = goal_d - half <= problem.tolerance
        first = np.zeros((0, 2), np.int64)
        sy, sx = grid.cell(problem.start)
        start_slack, goal_slack = half + 1e-9, problem.tolerance + half + 1e-9
    if not prune:
        goal_slack = math.inf
    widths = move_widths(h, L, relaxed=not certified)
    T = min(problem.max_steps, ped_pos.shape[0] - 1)
    history = np.zeros((T + 1, *grid.shape) if keep_path else (0, 0, 0), np.bool_)
    alive = np.zeros(T + 1, np.bool_)
    arrival = reach_search(
        free, goal_cells, np.ascontiguousarray(ped_pos, dtype=np.float64), np.asarray(thresh, np.float64),
        grid.x0, grid.y0, h, widths, sy, sx, first, np.asarray(problem.start, np.float64),
        np.asarray(r + ped_r + PEDESTRIAN_SKIN, np.float64), np.asarray(problem.goal, np.float64),
        goal_slack, L, start_slack, t0, T, history, alive,
    )
    arrival = None if arrival < 0 else int(arrival)
    last = int(np.flatnonzero(alive[t0:])[-1]) + t0 if alive[t0:].any() else t0
    extinct = arrival is None and last < T
    path = None
    if keep_path and certified:
        path = _backtrack(problem, grid, history, goal_cells, widths, first, thresh, t0, arrival, last, goal_d)
    return Bound(arrival, extinct, path)


def _first_moves(problem: Problem, grid: Grid, free: np.ndarray) -> np.ndarray:
    """Cells [S, 2] (row, column) whose centre one straight step from the exact start reaches without the
    simulator's sweep touching a wall."""
    L = problem.step_len * (1 + 1e-9)  # as the moves (see reach.move_widths)
    h = grid.h
    y, x = grid.cell(problem.start)
    k = int(math.ceil(L / h)) + 1
    rows = np.arange(max(0, y - k), min(grid.shape[0], y + k + 1))
    cols = np.arange(max(0, x - k), min(grid.shape[1], x + k + 1))
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    cx = grid.x0 + (cc + 0.5) * h
    cy = grid.y0 + (rr + 0.5) * h
    ok = (np.hypot(cx - problem.start[0], cy - problem.start[1]) <= L) & free[rr, cc]
    rr, cc, cx, cy = rr[ok], cc[ok], cx[ok], cy[ok]
    if len(rr) == 0:
        return np.zeros((0, 2), np.int64)
    if len(problem.walls):
        disp = np.stack([cx - problem.start[0], cy - problem.start[1]], -1)[None]
        start = np.broadcast_to(problem.start, disp.shape).copy()
        frac = sweep_discs(start, disp, np.full(disp.shape[:2], problem.radius), np.ones(disp.shape[:2], bool),
                           problem.walls[None], np.array([len(problem.walls)]))[0]
        keep = frac >= 1.0
        rr, cc = rr[keep], cc[keep]
    return np.ascontiguousarray(np.stack([rr, cc], -1).astype(np.int64))


def _backtrack(problem, grid, history, goal_cells, widths, first, thresh, t0, arrival, last, goal_d):
    """A certified path to the earliest arrival (or, with none, to the reachable cell nearest the goal,
    where the robot then waits): [steps + 1, 2] points, the start first."""
    K = (len(widths) - 1) // 2
    fut = problem.future
    at_start = [True]
    for t in range(t0 + 1, len(history)):
        d = np.hypot(*(fut.positions[t] - problem.start).T) if fut.positions.shape[1] else np.zeros(0)
        at_start.append(at_start[-1] and bool(np.all(d >= problem.radius + fut.radius + PEDESTRIAN_SKIN)))
    if arrival is not None:
        end_t = arrival
        cells = np.argwhere(history[end_t] & goal_cells)
    else:  # the reachable (step, cell) nearest the goal
        best, end_t, cells = math.inf, t0, np.zeros((0, 2), np.int64)
        for t in range(t0 + 1, last + 1):
            here = np.argwhere(history[t])
            if len(here):
                d = goal_d[here[:, 0], here[:, 1]]
                if d.min() < best - 1e-12:
                    best, end_t, cells = float(d.min()), t, here[[int(d.argmin())]]
        if len(cells) == 0:
            return np.repeat(problem.start[None], 1, axis=0)
    cell = cells[int(np.argmin(goal_d[cells[:, 0], cells[:, 1]]))]
    first_set = {(int(a), int(b)) for a, b in first}
    seq = [tuple(int(v) for v in cell)]
    t = end_t
    while t > t0 + 1:
        y, x = seq[-1]
        if (y, x) in first_set and at_start[t - 1 - t0]:
            break
        found = None
        best = math.inf
        for dy in range(-K, K + 1):
            w = widths[dy + K]
            if w < 0 or not 0 <= y + dy < grid.shape[0]:
                continue
            lo, hi = max(0, x - w), min(grid.shape[1] - 1, x + w)
            row = np.flatnonzero(history[t - 1, y + dy, lo : hi + 1])
            for c in row:
                cand = (y + dy, lo + int(c))
                d = abs(cand[0] - y) + abs(cand[1] - x)
                if d < best:
                    found, best = cand, d
        if found is None:
            raise RuntimeError("certified path lost its way back (a bug in the oracle)")
        seq.append(found)
        t -= 1
    # the robot held the start until the first move
    seq.reverse()
    hold = (t - 1) - t0
    xs, ys = grid.centres()
    pts = [problem.start] * (hold + 1) + [np.array([xs[c[1]], ys[c[0]]]) for c in seq]
    return np.array(pts)
