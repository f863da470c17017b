"""Steering a unicycle robot over a space-time time-to-go field (`marl_evo.oracle.reach.time_to_go`).

Each step the robot tries every two-action sequence of its own kinematics ((speed, turn) pairs of a
small set, the second held for a few more steps), rolls each out exactly, rules out those that touch a
wall or come closer than a margin to a pedestrian where the pedestrians will be (known to the oracle,
predicted by the predictive planner), and takes the first action of the sequence with the fewest steps
to the goal: the steps it rolls out plus the field's time to go where its safe part ends (a wall or a
pedestrian ahead cuts a sequence short; the steps cut off count as spent). A sequence must stay safe
for ``commit`` steps; ties go to the sequence that keeps the most room from the pedestrians, then to
the one that does not wait first. With no such sequence it takes
the one that stays safe longest; with no safe first action at all, the first in its order (``evade``
False: the oracle's choice) or, among those clear of the walls, the one that keeps the most clearance
from the predicted discs at the next step (``evade``: a standing robot in a walker's way steps aside). Turning a holonomic field into the actions of a robot that turns at a limited rate this way
needs no replanning: the field covers every cell and step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

UNSAFE = 1.0e9
FALLBACK = 1.0e5
"""Added to the walls-only time to go where the space-time field has no way from a position: any way
the field sees beats it, and among such positions the nearer the goal (walls alone) the better."""


@njit(cache=True, error_model="numpy")
def _point_wall(px, py, walls, cand, nc):
    best = np.inf
    for c in range(nc):
        k = cand[c]
        x1 = walls[k, 0]
        y1 = walls[k, 1]
        ex = walls[k, 2] - x1
        ey = walls[k, 3] - y1
        ll = ex * ex + ey * ey
        u = 0.0
        if ll > 0.0:
            u = ((px - x1) * ex + (py - y1) * ey) / ll
            u = min(1.0, max(0.0, u))
        dx = px - (x1 + u * ex)
        dy = py - (y1 + u * ey)
        d = math.sqrt(dx * dx + dy * dy)
        if d < best:
            best = d
    return best


@njit(cache=True, error_model="numpy")
def steer(
    px, py, heading, v_max, max_turn, radius, dt,
    speeds, turns,  # candidate speed fractions [A] and turn fractions [B] (of v_max, max_turn)
    hold,  # steps the second action is held after its first (horizon = 2 + hold)
    ped_pos,  # [horizon + 1, P, 2] pedestrians now (index 0) and at the next steps
    ped_r,  # [P]
    ped_margin,  # [horizon + 1] clearance [m] a position rolled out j steps must keep from a pedestrian
    walls,  # [K, 4]
    wall_margin,  # clearance [m] a rolled-out position must keep from the walls
    goal_x, goal_y, tolerance,
    field, s_now,  # [S + 1, H, W] int16 time to go; the field's index of the current step
    fallback,  # [H, W] int16 walls-only time to go, for where the field has no way (plus FALLBACK)
    x0, y0, h,
    room_cap,  # clearance [m] beyond which more room from pedestrians is not preferred
    commit,  # steps a sequence must stay safe for before anything else counts
    evade=False,  # with no safe first action: the one that keeps the most clearance at the next step
):
    """(speed, turn, score) of the chosen first action; score = steps to the goal (UNSAFE + ... when no
    sequence is safe)."""
    n_s = speeds.shape[0]
    n_t = turns.shape[0]
    horizon = 2 + hold
    S = field.shape[0] - 1
    H = field.shape[1]
    W = field.shape[2]
    reach = radius + wall_margin + horizon * v_max * dt + 1e-6
    cand = np.empty(walls.shape[0], np.int64)
    nc = 0
    for k in range(walls.shape[0]):
        if _point_wall(px, py, walls[k : k + 1], np.zeros(1, np.int64), 1) <= reach:
            cand[nc] = k
            nc += 1
    best_score = np.inf
    best_speed = 0.0
    best_turn = 0.0
    for a1 in range(n_s * n_t):
        v1 = speeds[a1 // n_t] * v_max
        w1 = turns[a1 % n_t] * max_turn
        h1 = heading + w1
        x1 = px + v1 * dt * math.cos(h1)
        y1 = py + v1 * dt * math.sin(h1)
        first_safe = _point_wall(x1, y1, walls, cand, nc) >= radius + wall_margin
        if first_safe:
            for p in range(ped_pos.shape[1]):
                if math.hypot(x1 - ped_pos[1, p, 0], y1 - ped_pos[1, p, 1]) - radius - ped_r[p] < ped_margin[1]:
                    first_safe = False
                    break
        if not first_safe:
            unsafe = UNSAFE + horizon * 1.0e3
            if evade:  # clear of the walls first, then the least overlap with the predicted discs next step
                if _point_wall(x1, y1, walls, cand, nc) < radius + wall_margin:
                    unsafe += 1.0e5
                gap = np.inf
                for p in range(ped_pos.shape[1]):
                    c = math.hypot(x1 - ped_pos[1, p, 0], y1 - ped_pos[1, p, 1]) - radius - ped_r[p] - ped_margin[1]
                    if c < gap:
                        gap = c
                if gap < 0.0:
                    unsafe += -1.0e2 * gap
            if unsafe < best_score:
                best_score = unsafe
                best_speed = v1
                best_turn = w1
            continue
        for a2 in range(n_s * n_t):
            v2 = speeds[a2 // n_t] * v_max
            w2 = turns[a2 % n_t] * max_turn
            x = x1
            y = y1
            hh = h1
            room = room_cap
            safe_steps = 0
            score = np.inf
            lx = px
            ly = py
            for j in range(1, horizon + 1):
                if j > 1:
                    hh = hh + w2
                    x = x + v2 * dt * math.cos(hh)
                    y = y + v2 * dt * math.sin(hh)
                if _point_wall(x, y, walls, cand, nc) < radius + wall_margin:
                    break
                ok = True
                for p in range(ped_pos.shape[1]):
                    c = math.hypot(x - ped_pos[j, p, 0], y - ped_pos[j, p, 1]) - radius - ped_r[p]
                    if c < ped_margin[j]:
                        ok = False
                        break
                    if c < room:
                        room = c
                if not ok:
                    break
                safe_steps = j
                lx = x
                ly = y
                if math.hypot(x - goal_x, y - goal_y) <= tolerance:
                    score = float(j)
                    break
            if safe_steps == 0:
                score = UNSAFE
            elif not score < np.inf:  # the field's time to go where the safe part ends, plus the steps cut off
                cx = int(math.floor((lx - x0) / h))
                cy = int(math.floor((ly - y0) / h))
                togo = 32767
                if 0 <= cx < W and 0 <= cy < H:
                    togo = field[min(s_now + safe_steps, S), cy, cx]
                if togo < 32767:
                    score = float(horizon + togo)
                elif 0 <= cx < W and 0 <= cy < H and fallback[cy, cx] < 32767:
                    score = FALLBACK + horizon + fallback[cy, cx]  # the field sees no way: walls alone
                else:  # off the grid: closer to the goal is better
                    score = 1.0e6 + math.hypot(lx - goal_x, ly - goal_y)
                if safe_steps < commit:
                    score += 1.0e4 * (commit - safe_steps)
            # ties (the field counts whole steps on its grid): more room from the pedestrians, then not
            # waiting (a sequence that waits first often ends on a cell of the same count)
            score += 0.3 * (1.0 - room / room_cap) + 0.2 * (1.0 - v1 / v_max)
            if score < best_score:
                best_score = score
                best_speed = v1
                best_turn = w1
    return best_speed, best_turn, best_score
