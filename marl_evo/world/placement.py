"""Where agents start and where goal-driven agents go: positions that keep agents apart.

Every agent's start disc keeps ``EnvConfig.start_clearance`` from every other agent's start disc, and
every goal-driven agent's goal disc (the robot's, and those of pedestrians with goals of their own)
keeps the same gap from every other goal disc, so that no episode starts with an overlap and every
goal-driven agent can arrive while the others stand on their goals. A config whose free space cannot
hold its agents that way raises `PlacementError` naming the config, instead of overlapping silently.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from marl_evo.config import EnvConfig
from marl_evo.maps import Map

PATH_MARGIN = 0.05
"""Extra clearance [m] kept between a walker's path (and start) and the walls."""
GOAL_WALL_MARGIN = 0.1
"""Extra clearance [m] kept between a goal-driven agent's start or goal and the walls."""
PLACEMENT_ROUNDS = 8
"""Fresh candidate batches drawn before a placement gives up."""
PREFERRED_GAP = 0.3
"""Gap [m] kept between start (and goal) discs where space allows; never less than
``EnvConfig.start_clearance``, to which crowded rooms are packed."""


class PlacementError(ValueError):
    """The free space of a config's map cannot hold its agents apart."""


def describe_config(config: EnvConfig) -> str:
    """A short name of a config for error messages: its map family and design variables."""
    fields = ", ".join(f"{k} = {v}" for k, v in config.variables().items())
    return f"EnvConfig(map_family = {config.map_family!r}, {fields}, start_clearance = {config.start_clearance})"


def draw_start_goal(
    world_map: Map, config: EnvConfig, rng: np.random.Generator, tries: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """A start and a goal whose straight distance lies in [goal_distance_min, goal_distance_max], both
    with the robot's clearance (+0.1 m); the map is connected for such a disc, so the goal is reachable.
    A map too small for goal_distance_min gives the farthest pair found within goal_distance_max."""
    clearance = config.robot_radius + GOAL_WALL_MARGIN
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


def pedestrian_starts(
    world_map: Map,
    radii: np.ndarray,
    taken: list[tuple[np.ndarray, float]],
    rng: np.random.Generator,
    gap: float = 0.2,
    config: EnvConfig | None = None,
) -> np.ndarray:
    """Start points of scripted walkers, with each walker's clearance from the walls, whose discs keep
    ``gap`` from each other and from the ``taken`` discs (position, radius).

    Candidates are picked greedily, `PREFERRED_GAP` apart (or ``gap`` if larger); where they cannot
    hold every walker so (a crowded room), the picks are moved apart to ``gap`` by `separate_discs`;
    where even that fails a `PlacementError` names ``config``."""
    n = len(radii)
    if n == 0:
        return np.zeros((0, 2))
    radii = np.asarray(radii, dtype=np.float64)
    clearance = float(radii.max()) + PATH_MARGIN
    taken_pos = np.array([p for p, _ in taken], dtype=np.float64).reshape(-1, 2)
    taken_r = np.array([r for _, r in taken], dtype=np.float64)
    candidates = world_map.sample_free(rng, 4 * n + 8, clearance)
    picks, ok = _pick_apart(candidates, taken_pos, taken_r, radii, max(float(gap), PREFERRED_GAP))
    if ok:
        return candidates[picks]
    moved = separate_discs(world_map, candidates[picks], radii, radii + PATH_MARGIN, taken_pos, taken_r, float(gap))
    if moved is not None:
        return moved
    where = describe_config(config) if config is not None else f"this {world_map.family} map"
    raise PlacementError(
        f"cannot place {n} walkers {gap:g} m apart (and from the robot's start and goal) in {where}: "
        "too many agents for the free space; use fewer pedestrians, a larger map or a smaller start_clearance"
    )


@njit(cache=True, error_model="numpy")
def _pick_apart(candidates, taken_pos, taken_r, radii, gap):  # pragma: no cover - compiled
    """Greedy picks, one per radius in order: the first unused candidate whose disc keeps ``gap`` from
    every disc placed so far (the taken ones first), else the first unused one (else candidate 0).
    Returns (picks, whether every pick kept the gap)."""
    m, t, n = len(candidates), len(taken_r), len(radii)
    placed = np.empty((t + n, 2))
    placed_r = np.empty(t + n)
    placed[:t] = taken_pos
    placed_r[:t] = taken_r
    used = np.zeros(m, np.bool_)
    picks = np.empty(n, np.int64)
    all_ok = True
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
            all_ok = False
            pick = first_unused if first_unused >= 0 else 0
        used[pick] = True
        picks[i] = pick
        placed[k] = candidates[pick]
        placed_r[k] = r
        k += 1
    return picks, all_ok


def separate_discs(
    world_map: Map,
    points: np.ndarray,
    radii: np.ndarray,
    wall_clearance: np.ndarray,
    fixed: np.ndarray,
    fixed_radii: np.ndarray,
    gap: float,
    iterations: int = 400,
) -> np.ndarray | None:
    """Discs moved apart until every pair, and every disc and the ``fixed`` ones, keep ``gap``, each
    centre ``wall_clearance`` [n] from the walls; None when that is not reached.

    Greedy random placement jams at about half the floor covered; a crowd of 17 in a one-room map of
    25 m^2 needs more. Overlapping discs push each other apart (half the overlap each, a step of at most
    0.1 m), a centre that comes too close to a wall is pushed back along the distance gradient, and a
    centre pushed out of the free space is brought back; a disc still caught (in a corner pocket) every
    `JUMP_EVERY` iterations jumps to the free grid cell farthest from the others. Where that jams, it
    starts again from discs laid one by one on the cells farthest from the others. Deterministic."""
    r = np.asarray(radii, dtype=np.float64)
    fixed = np.asarray(fixed, dtype=np.float64).reshape(-1, 2)
    fixed_radii = np.asarray(fixed_radii, dtype=np.float64)
    wall_clearance = np.asarray(wall_clearance, dtype=np.float64)
    if len(world_map.walls) and _too_dense(world_map, r, gap):
        return None
    out = _relax(world_map, np.asarray(points, dtype=np.float64), r, wall_clearance, fixed, fixed_radii, gap,
                 iterations)
    if out is None and len(world_map.walls):  # jammed: start again from a spread-out placement
        start = _spread_out(world_map, r, wall_clearance, fixed, fixed_radii)
        if start is not None:
            out = _relax(world_map, start, r, wall_clearance, fixed, fixed_radii, gap, 2 * iterations)
    return out


MAX_DENSITY = 0.8
"""Share of the free floor that the movable discs, each grown by half the gap, may cover at most
(random close packings of discs cover about 0.82); denser crowds are refused at once."""


def _too_dense(world_map: Map, r: np.ndarray, gap: float) -> bool:
    """The movable discs alone (the fixed ones may overlap each other: a path drawn as discs) would cover
    more than `MAX_DENSITY` of the floor."""
    covered = np.pi * np.sum((r + gap / 2) ** 2)
    return bool(covered > MAX_DENSITY * world_map.area)


def _spread_out(world_map: Map, r: np.ndarray, wall_clearance: np.ndarray, fixed: np.ndarray,
                fixed_radii: np.ndarray) -> np.ndarray | None:
    """Discs placed one by one, largest first, each on the free cell farthest from those placed (a
    denser start than random picks; deterministic)."""
    cells = np.argwhere(world_map.clearance_mask(float(wall_clearance.max())))
    if len(cells) == 0:
        return None
    spots = world_map.cell_centres(cells)
    placed, placed_r = list(fixed), list(fixed_radii)
    out = np.zeros((len(r), 2))
    for i in np.argsort(-r, kind="stable"):
        k = int(np.argmax(_gaps(spots, np.array(placed).reshape(-1, 2), np.array(placed_r), r[i])))
        out[i] = spots[k]
        placed.append(spots[k])
        placed_r.append(r[i])
    return out


def _relax(world_map: Map, p: np.ndarray, r: np.ndarray, wall_clearance: np.ndarray, fixed: np.ndarray,
           fixed_radii: np.ndarray, gap: float, iterations: int) -> np.ndarray | None:
    """The relaxation of `separate_discs` from the start ``p``."""
    p = p.copy()
    n = len(p)
    slack = 2e-3  # aim this far beyond the gap and the clearance; done once half of it is reached
    target = gap + slack
    walled = len(world_map.walls) > 0
    for it in range(iterations):
        d = p[:, None] - p[None]
        dist = np.hypot(d[..., 0], d[..., 1])
        np.fill_diagonal(dist, np.inf)
        over = np.maximum(r[:, None] + r[None] + target - dist, 0.0)
        push = (0.5 * over[..., None] * d / np.maximum(dist, 1e-9)[..., None]).sum(axis=1)
        if len(fixed):
            df = p[:, None] - fixed[None]
            dist_f = np.hypot(df[..., 0], df[..., 1])
            over_f = np.maximum(r[:, None] + fixed_radii[None] + target - dist_f, 0.0)
            push += (over_f[..., None] * df / np.maximum(dist_f, 1e-9)[..., None]).sum(axis=1)
            over = np.concatenate([over, over_f], axis=1)
        short = np.maximum(wall_clearance + slack - _signed_wall_distance(world_map, p), 0.0) if walled else np.zeros(n)
        if over.max(initial=0.0) <= slack / 2 and short.max(initial=0.0) <= slack / 2:
            return p
        if walled and it % JUMP_EVERY == JUMP_EVERY - 1:
            p = _jump_stuck(world_map, p, r, fixed, fixed_radii, target, over, short, wall_clearance, slack)
            continue
        length = np.hypot(push[:, 0], push[:, 1])
        p = p + push * (np.minimum(length, 0.1) / np.maximum(length, 1e-12))[:, None]
        if walled:  # back to the walls' clearance along the signed distance's gradient
            h = 1e-4
            sd = _signed_wall_distance(world_map, p)
            short = np.maximum(wall_clearance + slack - sd, 0.0)
            if short.any():
                k = np.flatnonzero(short)
                q = p[k]
                grad = np.stack([
                    _signed_wall_distance(world_map, q + [h, 0.0]) - _signed_wall_distance(world_map, q - [h, 0.0]),
                    _signed_wall_distance(world_map, q + [0.0, h]) - _signed_wall_distance(world_map, q - [0.0, h]),
                ], axis=1) / (2 * h)
                grad /= np.maximum(np.hypot(grad[:, 0], grad[:, 1]), 1e-12)[:, None]
                p[k] = q + short[k, None] * grad
    return None


JUMP_EVERY = 40
"""Relaxation iterations between jumps of the discs that are still caught."""


def _jump_stuck(world_map: Map, p: np.ndarray, r: np.ndarray, fixed: np.ndarray, fixed_radii: np.ndarray,
                target: float, over: np.ndarray, short: np.ndarray, wall_clearance: np.ndarray,
                slack: float) -> np.ndarray:
    """Each disc that still overlaps or touches a wall moves to the cell centre (of a 0.2 m lattice with
    the largest wall clearance) that leaves it the largest gap to every other disc, if that is better."""
    caught = np.flatnonzero((over.max(axis=1) > slack / 2) | (short > slack / 2))
    if len(caught) == 0:
        return p
    mask = world_map.clearance_mask(float(wall_clearance.max()) + slack)
    cells = np.argwhere(mask[::2, ::2]) * 2
    if len(cells) == 0:
        return p
    spots = world_map.cell_centres(cells)
    p = p.copy()
    for i in caught:
        others = np.concatenate([np.delete(p, i, axis=0), fixed])
        others_r = np.concatenate([np.delete(r, i), fixed_radii])
        here = _gaps(p[i][None], others, others_r, r[i])[0] if short[i] <= slack / 2 else -np.inf
        gaps = _gaps(spots, others, others_r, r[i])
        k = int(np.argmax(gaps))
        if gaps[k] > here:
            p[i] = spots[k]
    return p


def _signed_wall_distance(world_map: Map, points: np.ndarray) -> np.ndarray:
    """Distance to the nearest wall, negative outside the free space."""
    d = world_map.distance_to_walls(points)
    return np.where(world_map.contains(points), d, -d)


def goal_driven_starts_goals(
    world_map: Map,
    config: EnvConfig,
    radii: np.ndarray,
    starts_taken: list[tuple[np.ndarray, float]],
    goals_taken: list[tuple[np.ndarray, float]],
    rng: np.random.Generator,
    batch: int = 32,
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals [n, 2] of goal-driven pedestrians, one after the other: each start keeps
    ``config.start_clearance`` from every start placed so far (``starts_taken`` first), each goal the
    same from every goal placed so far (``goals_taken`` first), both with the walker's radius + 0.1 m
    from the walls, the goal ``goal_distance_min``-``goal_distance_max`` from the start (the farthest
    pair within ``goal_distance_max`` where the map is too small). In a crowded map, where no candidate
    keeps the gap, the closest candidates are taken and then moved apart by `separate_discs`."""
    n = len(radii)
    radii = np.asarray(radii, dtype=np.float64)
    starts, goals = np.zeros((n, 2)), np.zeros((n, 2))
    if n == 0:
        return starts, goals
    gap = config.start_clearance
    preferred = max(gap, PREFERRED_GAP)
    lo, hi = config.goal_distance_min, config.goal_distance_max
    s_pos = [p for p, _ in starts_taken]
    s_r = [r for _, r in starts_taken]
    g_pos = [p for p, _ in goals_taken]
    g_r = [r for _, r in goals_taken]
    crowded = False
    for i, r in enumerate(radii):
        sp, sr = np.array(s_pos).reshape(-1, 2), np.array(s_r)
        gp, gr = np.array(g_pos).reshape(-1, 2), np.array(g_r)
        best, best_key = None, (-np.inf, -np.inf)
        for _ in range(PLACEMENT_ROUNDS):
            pts = world_map.sample_free(rng, batch, float(r) + GOAL_WALL_MARGIN)
            start_gap, goal_gap = _gaps(pts, sp, sr, r), _gaps(pts, gp, gr, r)
            d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
            apart = (start_gap[:, None] >= preferred) & (goal_gap[None] >= preferred) & (d > 0)
            within = np.argwhere(apart & (d >= lo) & (d <= hi))
            if len(within):
                best, best_key = (pts[within[0, 0]], pts[within[0, 1]]), (np.inf, np.inf)
                break
            # otherwise the pair that keeps the most of the gap, then the farthest within the goal range
            worst = np.minimum(np.minimum(start_gap[:, None], goal_gap[None]), preferred)
            score = np.where(d > 0, worst, -np.inf)
            span = np.where((d <= hi) & (d > 0), d, -1.0)
            k = int(np.lexsort((span.ravel(), score.ravel()))[-1])
            key = (float(score.flat[k]), float(span.flat[k]))
            if key > best_key:
                best, best_key = (pts[k // len(pts)], pts[k % len(pts)]), key
        crowded |= best_key[0] < gap
        starts[i], goals[i] = best
        s_pos.append(starts[i])
        s_r.append(float(r))
        g_pos.append(goals[i])
        g_r.append(float(r))
    if crowded:
        fixed_s = np.array([p for p, _ in starts_taken]).reshape(-1, 2)
        fixed_g = np.array([p for p, _ in goals_taken]).reshape(-1, 2)
        clearance = radii + GOAL_WALL_MARGIN
        moved_s = separate_discs(world_map, starts, radii, clearance, fixed_s, np.array([r for _, r in starts_taken]), gap)
        moved_g = separate_discs(world_map, goals, radii, clearance, fixed_g, np.array([r for _, r in goals_taken]), gap)
        if moved_s is None or moved_g is None:
            raise PlacementError(
                f"cannot place {n} pedestrians with starts and goals {gap:g} m from the other agents' in "
                f"{describe_config(config)}: too many agents for the free space; use fewer pedestrians, a larger "
                "map or a smaller start_clearance"
            )
        starts, goals = moved_s, moved_g
    return starts, goals


def _gaps(points: np.ndarray, pos: np.ndarray, radii: np.ndarray, r: float) -> np.ndarray:
    """For each point [m, 2], as the centre of a disc of radius r, the smallest gap to the discs
    (pos, radii); inf where there are none."""
    if len(pos) == 0:
        return np.full(len(points), np.inf)
    return (np.linalg.norm(points[:, None] - pos[None], axis=-1) - radii[None] - r).min(axis=1)


def new_goal(
    world_map: Map,
    config: EnvConfig,
    here: np.ndarray,
    radius: float,
    others: np.ndarray,
    others_r: np.ndarray,
    rng: np.random.Generator,
    batch: int = 16,
) -> np.ndarray:
    """A new goal for a goal-driven agent at ``here`` that arrived: ``goal_distance_min``-``max`` away
    where possible, its disc ``config.start_clearance`` from the discs ``others`` [k, 2] (other agents'
    goals and positions, radii ``others_r``). Where no candidate keeps the gap after
    `PLACEMENT_ROUNDS` batches, the candidate farthest from the others (an agent mid-episode is never
    stopped for want of a goal)."""
    lo, hi = config.goal_distance_min, config.goal_distance_max
    best, best_key = here.copy(), (-np.inf, -np.inf)
    for _ in range(PLACEMENT_ROUNDS):
        try:
            candidates = world_map.sample_free(rng, batch, radius + GOAL_WALL_MARGIN)
        except ValueError:
            return best
        d = np.linalg.norm(candidates - here, axis=1)
        if len(others):
            gaps = (np.linalg.norm(candidates[:, None] - others[None], axis=-1) - others_r[None] - radius).min(axis=1)
        else:
            gaps = np.full(len(candidates), np.inf)
        apart = gaps >= config.start_clearance
        ok = np.flatnonzero(apart & (d >= lo) & (d <= hi))
        if len(ok):
            return candidates[ok[0]]
        # otherwise prefer candidates that keep the gap, then the farthest within the goal range
        key = np.stack([apart.astype(float), np.where(d <= hi, d, -1.0)], axis=1)
        k = int(np.lexsort((key[:, 1], key[:, 0]))[-1])
        if tuple(key[k]) > best_key:
            best, best_key = candidates[k], tuple(key[k])
    return best
