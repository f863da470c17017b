"""Space-time reachability of a holonomic disc on a grid: the compiled kernels of the oracle.

reachable(t0) is the start; reachable(t + 1) = dilate(reachable(t), one step's moves) AND free(t + 1),
where free(t) is the cells the robot's disc may occupy at step t (clear of every wall, and of every
pedestrian where it stands at step t). A cell is a goal cell when its disc is within the goal
tolerance. The kernel returns the earliest step at which a goal cell is reachable (or -1).

The same kernel computes both bounds of `marl_evo.oracle.ceiling`; they differ only in the masks and
the moves the caller passes:

* the *certified* search: the robot stands on cell centres (after a first move from its exact start),
  the moves join centres at most one step's travel apart, and every clearance has a margin, so each
  path it finds is a trajectory the simulator accepts;
* the *proven* search: a cell stands for its whole square (clearances, goal tolerance and moves
  relaxed by the square's size), so every trajectory the simulator could accept stays inside its
  reachable sets, and "unreachable" is a proof.

Moves are given per row offset ``dy`` in [-K, K] as the largest column offset ``widths[dy + K]``
(both move sets are symmetric intervals on every row), so the dilation is K + 1 prefix-sum look-ups
per cell instead of one per move.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _stamp(stamp, mark, pos, thresh, x0, y0, h, H, W):
    """stamp[y, x] = mark for every cell whose centre lies within ``thresh[j]`` (strictly) of ``pos[j]``."""
    for j in range(pos.shape[0]):
        px = pos[j, 0]
        py = pos[j, 1]
        rj = thresh[j]
        if rj <= 0.0:
            continue
        c0 = max(0, int(math.floor((px - rj - x0) / h - 0.5)))
        c1 = min(W - 1, int(math.ceil((px + rj - x0) / h - 0.5)))
        r0 = max(0, int(math.floor((py - rj - y0) / h - 0.5)))
        r1 = min(H - 1, int(math.ceil((py + rj - y0) / h - 0.5)))
        r2 = rj * rj
        for y in range(r0, r1 + 1):
            cy = y0 + (y + 0.5) * h - py
            for x in range(c0, c1 + 1):
                cx = x0 + (x + 0.5) * h - px
                if cx * cx + cy * cy < r2:
                    stamp[y, x] = mark


@njit(cache=True, error_model="numpy")
def point_free(px, py, pos, thresh):
    """Whether the point is at least ``thresh[j]`` from every ``pos[j]``."""
    for j in range(pos.shape[0]):
        dx = px - pos[j, 0]
        dy = py - pos[j, 1]
        if dx * dx + dy * dy < thresh[j] * thresh[j]:
            return False
    return True


@njit(cache=True, error_model="numpy")
def reach_search(
    free_static,  # [H, W] bool: the disc clears every wall there
    goal_cells,  # [H, W] bool: the disc is within the goal tolerance there
    ped_pos,  # [T + 1, P, 2] pedestrians' centres at every step
    ped_thresh,  # [P] a cell is blocked at step t when its centre is closer than this to pedestrian j
    x0, y0, h,  # grid origin (lower-left corner) and cell side
    widths,  # [2K + 1] int: largest column offset of a move, per row offset
    start_cell_y, start_cell_x,  # a cell reachable at step t0 (-1: none; the start is a point, see below)
    first_moves,  # [S, 2] int cells the robot can reach in one move from its exact start point
    start_point,  # [2] the exact start point (it may stay there; used when first_moves is non-empty)
    start_thresh,  # [P] clearance a pedestrian needs from the start point (as ped_thresh, for a point)
    goal, goal_slack,  # goal centre and the distance beyond which a cell can no more reach it in time:
    step_len,  # |c - goal| - goal_slack > step_len * (steps left) prunes a cell
    start_slack,  # |c - start| - start_slack > step_len * (steps taken) prunes a cell (inf: no pruning)
    t0, T,  # first and last step
    history,  # [T + 1, H, W] bool written with every step's reachable set (shape [0, 0, 0]: not kept)
    alive,  # [T + 1] bool written: whether the reachable set was non-empty at each step
):
    """Earliest step in (t0, T] at which a goal cell is reachable, or -1. See the module docstring."""
    H, W = free_static.shape
    K = (widths.shape[0] - 1) // 2
    keep = history.shape[0] > 0
    prev = np.zeros((H, W), np.bool_)
    nxt = np.zeros((H, W), np.bool_)
    stamp = np.full((H, W), -1, np.int64)
    cnt = np.zeros((H, W + 1), np.int32)
    rmin, rmax, cmin, cmax = H, -1, W, -1
    if start_cell_y >= 0:
        prev[start_cell_y, start_cell_x] = True
        rmin = rmax = start_cell_y
        cmin = cmax = start_cell_x
    at_start = first_moves.shape[0] > 0
    fr0, fr1, fc0, fc1 = H, -1, W, -1
    for k in range(first_moves.shape[0]):
        fr0 = min(fr0, first_moves[k, 0])
        fr1 = max(fr1, first_moves[k, 0])
        fc0 = min(fc0, first_moves[k, 1])
        fc1 = max(fc1, first_moves[k, 1])
    if keep:
        history[t0] = prev
    alive[t0] = rmax >= 0 or at_start
    for t in range(t0, T):
        mark = t + 1
        _stamp(stamp, mark, ped_pos[t + 1], ped_thresh, x0, y0, h, H, W)
        have_prev = rmax >= 0
        # the rows and columns that can be reached at t + 1
        r0, r1, c0, c1 = H, -1, W, -1
        if have_prev:
            r0 = max(0, rmin - K)
            r1 = min(H - 1, rmax + K)
            c0 = max(0, cmin - K)
            c1 = min(W - 1, cmax + K)
            for y in range(rmin, rmax + 1):
                cnt[y, cmin] = 0
                for x in range(cmin, cmax + 1):
                    cnt[y, x + 1] = cnt[y, x] + (1 if prev[y, x] else 0)
        nrmin, nrmax, ncmin, ncmax = H, -1, W, -1
        left = step_len * (T - t - 1)
        taken = step_len * (t + 1 - t0)
        arrived = False
        if have_prev:
            for y in range(r0, r1 + 1):
                cy = y0 + (y + 0.5) * h
                for x in range(c0, c1 + 1):
                    if not free_static[y, x] or stamp[y, x] == mark:
                        continue
                    cx = x0 + (x + 0.5) * h
                    if math.hypot(cx - goal[0], cy - goal[1]) - goal_slack > left:
                        continue
                    if math.hypot(cx - start_point[0], cy - start_point[1]) - start_slack > taken:
                        continue
                    found = False
                    for dy in range(-K, K + 1):
                        yy = y + dy
                        if yy < rmin or yy > rmax:
                            continue
                        w = widths[dy + K]
                        if w < 0:
                            continue
                        lo = max(x - w, cmin)
                        hi = min(x + w, cmax)
                        if lo > hi:
                            continue
                        if cnt[yy, hi + 1] - cnt[yy, lo] > 0:
                            found = True
                            break
                    if found:
                        nxt[y, x] = True
                        nrmin = min(nrmin, y)
                        nrmax = max(nrmax, y)
                        ncmin = min(ncmin, x)
                        ncmax = max(ncmax, x)
                        if goal_cells[y, x]:
                            arrived = True
        if at_start:  # moves from the exact start point, which the robot held until step t
            for k in range(first_moves.shape[0]):
                y = first_moves[k, 0]
                x = first_moves[k, 1]
                if not free_static[y, x] or stamp[y, x] == mark:
                    continue
                nxt[y, x] = True
                nrmin = min(nrmin, y)
                nrmax = max(nrmax, y)
                ncmin = min(ncmin, x)
                ncmax = max(ncmax, x)
                if goal_cells[y, x]:
                    arrived = True
            at_start = point_free(start_point[0], start_point[1], ped_pos[t + 1], start_thresh)
        # clear what is left of the previous set outside the new window, then swap
        if have_prev:
            for y in range(rmin, rmax + 1):
                for x in range(cmin, cmax + 1):
                    prev[y, x] = False
        prev, nxt = nxt, prev
        rmin, rmax, cmin, cmax = nrmin, nrmax, ncmin, ncmax
        if keep:
            history[t + 1] = prev
        alive[t + 1] = rmax >= 0 or at_start
        if arrived:
            return t + 1
        if not alive[t + 1]:
            return -1
    return -1


def move_widths(h: float, step_len: float, relaxed: bool) -> np.ndarray:
    """Largest column offset of a one-step move per row offset, [2K + 1] (-1: no move on that row).

    Certified: centre distance at most ``step_len``. Relaxed (proven): some point of one square within
    ``step_len`` of some point of the other, i.e. the gap between the squares at most ``step_len``."""
    reach = step_len / h
    if relaxed:
        k = int(math.floor(reach)) + 1
        out = np.full(2 * k + 1, -1, np.int64)
        for dy in range(-k, k + 1):
            gy = max(abs(dy) - 1, 0)
            if gy > reach:
                continue
            gx = math.sqrt(max(reach * reach - gy * gy, 0.0))
            out[dy + k] = int(math.floor(gx + 1e-12)) + 1
        return out
    # a move of exactly one step's travel is allowed: the simulator clips the speed to the top speed,
    # which moves the robot at most rounding short of the cell centre (far inside every margin)
    limit = reach * reach * (1 + 1e-9)
    k = int(math.floor(math.sqrt(limit)))
    out = np.full(2 * k + 1, -1, np.int64)
    for dy in range(-k, k + 1):
        w = int(math.floor(math.sqrt(max(limit - dy * dy, 0.0))))
        while (w + 1) ** 2 + dy * dy <= limit:
            w += 1
        while w >= 0 and w * w + dy * dy > limit:
            w -= 1
        out[dy + k] = w
    return out


UNREACHABLE = np.int16(32767)
"""Time to go of a cell from which the goal cannot be reached."""


@njit(cache=True, error_model="numpy")
def time_to_go(
    free_static,  # [H, W] bool
    goal_cells,  # [H, W] bool
    ped_pos,  # [S + 1, P, 2] pedestrians' centres at the steps t0 .. t0 + S of the field
    ped_thresh,  # [S + 1, P] a cell is blocked at step s when its centre is closer than this to pedestrian j
    x0, y0, h,
    offsets,  # [M, 2] int (dy, dx): one step's moves between cells
    terminal,  # [H, W] int16: steps to go after the last step of the field (UNREACHABLE: none)
    out,  # [S + 1, H, W] int16, written: steps from (step t0 + s, cell) to the goal
    cone_x, cone_y, cone_step,  # only cells within cone_step * s (+ 2 cells) of (cone_x, cone_y) at step s
):
    """Backward space-time dynamic programming: ``out[s, c]`` is the fewest steps from cell c at step
    t0 + s to a goal cell, moving between cells by ``offsets`` and standing only on cells free at each
    step; after the field's last step, ``terminal`` (e.g. a static distance to go) takes over. Cells the
    robot cannot be on at step s (outside its cone of travel from where it is at step t0, of
    ``cone_step`` per step; inf: no cone) are left UNREACHABLE: nothing reads them."""
    S = ped_pos.shape[0] - 1
    H, W = free_static.shape
    stamp = np.full((H, W), -1, np.int64)
    inf = 32767
    for s in range(S, -1, -1):
        _stamp(stamp, s, ped_pos[s], ped_thresh[s], x0, y0, h, H, W)
        r0, r1, c0, c1 = 0, H - 1, 0, W - 1
        if cone_step < np.inf:
            rad = cone_step * s + 2.0 * h
            r0 = max(0, int(math.floor((cone_y - rad - y0) / h)))
            r1 = min(H - 1, int(math.ceil((cone_y + rad - y0) / h)))
            c0 = max(0, int(math.floor((cone_x - rad - x0) / h)))
            c1 = min(W - 1, int(math.ceil((cone_x + rad - x0) / h)))
            for y in range(H):
                for x in range(W):
                    out[s, y, x] = inf
        for y in range(r0, r1 + 1):
            for x in range(c0, c1 + 1):
                if not free_static[y, x] or stamp[y, x] == s:
                    out[s, y, x] = inf
                elif goal_cells[y, x]:
                    out[s, y, x] = 0
                elif s == S:
                    out[s, y, x] = terminal[y, x]
                else:
                    best = inf
                    for m in range(offsets.shape[0]):
                        yy = y + offsets[m, 0]
                        xx = x + offsets[m, 1]
                        if 0 <= yy < H and 0 <= xx < W:
                            v = out[s + 1, yy, xx]
                            if v < best:
                                best = v
                    out[s, y, x] = best + 1 if best < inf - 1 else inf


def move_offsets(widths: np.ndarray) -> np.ndarray:
    """The (dy, dx) moves [M, 2] of a `move_widths` table."""
    k = (len(widths) - 1) // 2
    return np.array([(dy, dx) for dy in range(-k, k + 1) if widths[dy + k] >= 0
                     for dx in range(-widths[dy + k], widths[dy + k] + 1)], dtype=np.int64)


@njit(cache=True, error_model="numpy")
def static_time_to_go(free_static, goal_cells, offsets, out):
    """Fewest moves from every cell to a goal cell with no pedestrians (breadth-first from the goal
    cells; `UNREACHABLE` where there is no way), written into ``out`` [H, W] int16."""
    H, W = free_static.shape
    inf = 32767
    qy = np.empty(H * W, np.int64)
    qx = np.empty(H * W, np.int64)
    head = 0
    tail = 0
    for y in range(H):
        for x in range(W):
            out[y, x] = inf
            if free_static[y, x] and goal_cells[y, x]:
                out[y, x] = 0
                qy[tail] = y
                qx[tail] = x
                tail += 1
    while head < tail:
        y = qy[head]
        x = qx[head]
        head += 1
        d = out[y, x]
        if d >= inf - 1:
            continue
        for m in range(offsets.shape[0]):
            yy = y + offsets[m, 0]
            xx = x + offsets[m, 1]
            if 0 <= yy < H and 0 <= xx < W and free_static[yy, xx] and out[yy, xx] == inf:
                out[yy, xx] = d + 1
                qy[tail] = yy
                qx[tail] = xx
                tail += 1
