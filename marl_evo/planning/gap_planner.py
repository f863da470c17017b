"""The gap waypoint planner (the paper's appendix "Local Waypoint Planner", after Xu et al.'s Potential Gap).

It reads one 360-degree scan per agent (ranges [M, B], beam b at angle 2 pi b / B in the agent's frame,
counter-clockwise from straight ahead, capped at ``max_range``) and the global plan goal in the same
frame, and returns a local waypoint. Steps, per scan:

1. Raw gaps. *Swept*: a run of max-range beams whose bounding scan points (the last hit before the run
   and the first after it) are more than 2 r apart. *Radial*: a jump in range between two neighbouring
   hit beams larger than 2 r (r: the agent's radius).
2. Simplified gaps. A radial gap that opens (range jumps up going counter-clockwise) is merged with a
   later gap that closes (a radial jump down, or the end of a swept gap; or an opening swept gap with a
   later closing radial one) when every beam between them reaches at least 2 r beyond both near sides
   and the two near sides are more than 2 r apart: a doorway or corridor seen at an angle becomes one
   swept gap with good visibility. A radial gap left alone is turned into a swept-like gap: its far side
   becomes the scan point nearest its near side within a quarter turn behind it (the narrowest passage
   past that edge), and it is dropped if that passage is not wider than 2 r.
3. Manipulated gaps. Gaps wider than ``reduce_angle`` are narrowed to ``reduce_angle`` around the goal's
   direction; then each side is inflated by a disc of ``inflation`` x r (its angle moves inwards by
   asin(inflation r / range)): the directions in which a straight run passes the side; a gap whose
   inflated sides cross is dropped.
4. A waypoint in every gap, in the goal's direction when that lies inside the inflated gap, else in the
   direction of the inflated side nearest the goal's (biased to the goal's side); at the goal itself
   when it is in sight in that direction, else r beyond the gap's chord; and never farther than a disc
   of ``inflation`` x r can run straight along that direction before touching a scan hit (line of sight).
   A gap whose waypoint is less than ``min_advance`` away is dropped.
5. Selection: the waypoint of least cost = its distance to the goal + ``obstacle_weight`` x
   exp(-(clearance - r) / ``obstacle_scale``), clearance being its distance to the nearest scan hit.

When the goal is in sight (a disc of ``inflation`` x r can run straight to it without touching a scan
hit) it is the waypoint, whatever the gaps. When no gap survives and the goal is not in sight (an agent
pressed against a wall, a dead end), ``found`` is False and the waypoint is the end, nearest the goal,
of the straight runs of up to 1 m (72 directions) the agent can make: it slides along the wall or backs
out rather than pushing into it. The kernel is compiled (numba), one scan
after the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["GAP_MERGED", "GAP_RADIAL", "GAP_SWEPT", "Gaps", "find_gaps", "gap_waypoints", "reachable"]

GAP_SWEPT = 0
GAP_RADIAL = 1
GAP_MERGED = 2
MAX_GAPS = 64
"""Gaps kept per scan (the rest are ignored)."""


@dataclass(frozen=True)
class Gaps:
    """The manipulated gaps of M scans (padded to G per scan) and the chosen waypoints.

    ``side_a`` / ``side_b`` [M, G, 2]: the inflated side points in the agent's frame (a: the clockwise
    side); ``beams`` [M, G, 2]: the beam indices of the sides before inflation (b may exceed B - 1: it
    wraps); ``kind`` [M, G]: GAP_SWEPT, GAP_RADIAL or GAP_MERGED; ``waypoint`` [M, G, 2] and ``cost``
    [M, G] (inf where the gap was dropped); ``count`` [M]: gaps found; ``waypoints`` [M, 2]: the
    selected waypoint; ``found`` [M]: a gap was selected or the goal is in sight; ``goal_visible`` [M].
    """

    count: np.ndarray
    side_a: np.ndarray
    side_b: np.ndarray
    beams: np.ndarray
    kind: np.ndarray
    waypoint: np.ndarray
    cost: np.ndarray
    waypoints: np.ndarray
    found: np.ndarray
    goal_visible: np.ndarray

    def valid(self) -> np.ndarray:
        """bool [M, G]: the gap exists and was not dropped."""
        return np.isfinite(self.cost)


@njit(cache=True)
def _point(ranges, u, step):
    b = u % len(ranges)
    a = u * step
    return ranges[b] * math.cos(a), ranges[b] * math.sin(a)


@njit(cache=True)
def _dist(ranges, u, v, step):
    ax, ay = _point(ranges, u, step)
    bx, by = _point(ranges, v, step)
    return math.hypot(ax - bx, ay - by)


@njit(cache=True)
def _wrap(a):
    return math.pi - ((math.pi - a) % (2.0 * math.pi))


@njit(cache=True)
def _raw_gaps(ranges, max_range, r, ga, gb, gk):
    """Raw gaps of one scan into ga, gb (unwrapped beam indices), gk (kind); -1 if every beam is free."""
    n = len(ranges)
    step = 2.0 * math.pi / n
    s0 = int(np.argmin(ranges))  # the nearest hit: never inside a gap, so no gap wraps past the start
    if ranges[s0] >= max_range - 1e-6:
        return -1
    count = 0
    start = -1
    for u in range(s0 + 1, s0 + n + 1):
        fc = ranges[u % n] >= max_range - 1e-6
        fp = ranges[(u - 1) % n] >= max_range - 1e-6
        if count >= len(ga):
            break
        if fc and not fp:
            start = u - 1
        elif fp and not fc:
            if _dist(ranges, start, u, step) > 2.0 * r:
                ga[count], gb[count], gk[count] = start, u, 0
                count += 1
        elif not fp and not fc and abs(ranges[u % n] - ranges[(u - 1) % n]) > 2.0 * r:
            ga[count], gb[count], gk[count] = u - 1, u, 1
            count += 1
    return count


@njit(cache=True)
def _merge(ranges, r, ga, gb, gk, count):
    """Radial gaps merged with later closing gaps into swept ones, in place; the new count."""
    n = len(ranges)
    step = 2.0 * math.pi / n
    top = 0
    for i in range(count):
        a, b, k = ga[i], gb[i], gk[i]
        closing = k != 1 or ranges[a % n] > ranges[b % n]
        best = -1
        if closing:
            for j in range(top - 1, -1, -1):
                sa, sk = ga[j], gk[j]
                if b - sa >= n // 2:
                    break
                opening = sk != 1 or ranges[sa % n] < ranges[gb[j] % n]
                if not opening or (sk != 1 and k != 1):
                    continue
                near = max(ranges[sa % n], ranges[b % n])
                low = np.inf
                for u in range(sa + 1, b):
                    low = min(low, ranges[u % n])
                if low >= near + 2.0 * r and _dist(ranges, sa, b, step) > 2.0 * r:
                    best = j
        if best >= 0:
            gb[best], gk[best] = b, 2
            top = best + 1
        else:
            ga[top], gb[top], gk[top] = a, b, k
            top += 1
    return top


@njit(cache=True)
def _ray_clear(ranges, max_range, r, rho, theta):
    """How far [m] the agent can move from the scan's origin along ``theta`` keeping ``rho`` from every
    scan hit (inf if none is in the way). A hit already nearer than ``rho`` only has to stay r away
    (the agent must be able to move off a wall it is close to)."""
    n = len(ranges)
    step = 2.0 * math.pi / n
    cx, cy = math.cos(theta), math.sin(theta)
    best = np.inf
    for u in range(n):
        if ranges[u] >= max_range - 1e-6:
            continue
        keep = rho if ranges[u] >= rho else r
        hx, hy = ranges[u] * math.cos(u * step), ranges[u] * math.sin(u * step)
        along = hx * cx + hy * cy
        across = abs(hx * cy - hy * cx)
        if along > 0.0 and across < keep:
            best = min(best, max(along - math.sqrt(keep * keep - across * across), 0.0))
    return best


@njit(cache=True)
def _reachable(ranges, max_range, r, rho, px, py):
    """The agent can move straight from the scan's origin to (px, py) (see `_ray_clear`)."""
    d = math.hypot(px, py)
    if d <= 1e-12:
        return True
    return _ray_clear(ranges, max_range, r, rho, math.atan2(py, px)) >= d


@njit(cache=True)
def _plan_scan(ranges, max_range, r, gx, gy, inflation, reduce_angle, obstacle_weight, obstacle_scale,
               min_advance, ga, gb, gk, out_a, out_b, out_wp, out_cost):
    """One scan: gaps, their waypoints and costs into the out arrays; returns (count, best, visible)."""
    n = len(ranges)
    step = 2.0 * math.pi / n
    rho = r * inflation  # the disc that sight lines and gap sides are checked with
    visible = _reachable(ranges, max_range, r, rho, gx, gy)
    goal_dist = math.hypot(gx, gy)
    count = _raw_gaps(ranges, max_range, r, ga, gb, gk)
    goal_angle = math.atan2(gy, gx)
    if count < 0:  # every beam free: one gap all around, centred on the goal
        count = 1
        c = round(goal_angle / step)
        ga[0], gb[0], gk[0] = c - n // 2, c + n // 2, 0
    else:
        count = _merge(ranges, r, ga, gb, gk, count)
    best = -1
    best_cost = np.inf
    for i in range(count):
        a, b, k = ga[i], gb[i], gk[i]
        out_cost[i] = np.inf
        if k == 1:  # a lone radial gap: its far side becomes the narrowest passage past the near edge
            opening = ranges[a % n] < ranges[b % n]
            near = a if opening else b
            width = np.inf
            far = near
            lo = near + 1 if opening else near - n // 4
            hi = near + n // 4 if opening else near - 1
            for u in range(lo, hi + 1):
                d = _dist(ranges, near, u, step)
                if d < width:
                    width, far = d, u
            if width <= 2.0 * r:
                ga[i], gb[i] = (near, far) if opening else (far, near)
                continue
            a, b = (near, far) if opening else (far, near)
            ga[i], gb[i] = a, b
        # narrow wide gaps to reduce_angle around the goal's direction
        theta_a = a * step
        theta_b = b * step
        span = theta_b - theta_a
        g = theta_a + ((goal_angle - theta_a) % (2.0 * math.pi))
        if span > reduce_angle:
            half = 0.5 * reduce_angle
            centre = min(max(g, theta_a + half), theta_b - half)
            if g > theta_b and (g - theta_b) > (theta_a + 2.0 * math.pi - g):
                centre = theta_a + half  # the goal is nearer the clockwise side, going round
            a = round((centre - half) / step)
            b = round((centre + half) / step)
        ax, ay = _point(ranges, a, step)
        bx, by = _point(ranges, b, step)
        if math.hypot(bx - ax, by - ay) <= 2.0 * r:
            continue
        # inflate each side by a disc of inflation x r: the directions a straight run can take past it
        ra, rb = math.hypot(ax, ay), math.hypot(bx, by)
        ta = a * step + math.asin(min(1.0, rho / max(ra, 1e-9)))
        tb = b * step - math.asin(min(1.0, rho / max(rb, 1e-9)))
        out_a[i, 0], out_a[i, 1] = ra * math.cos(ta), ra * math.sin(ta)
        out_b[i, 0], out_b[i, 1] = rb * math.cos(tb), rb * math.sin(tb)
        if tb <= ta:
            continue
        g = ta + ((goal_angle - ta) % (2.0 * math.pi))
        inside = g <= tb
        if not inside:  # biased to the goal's side of the gap
            g = tb if (g - tb) < (ta + 2.0 * math.pi - g) else ta
        cx, cy = math.cos(g), math.sin(g)
        # through the gap: the chord's distance in that direction plus r; the goal itself if nearer
        den = cx * (by - ay) - cy * (bx - ax)
        through = (ax * (by - ay) - ay * (bx - ax)) / den if abs(den) > 1e-12 else min(ra, rb)
        want = max(through, 0.0) + r
        if inside:
            want = min(want, goal_dist) if visible else want
        reach = _ray_clear(ranges, max_range, r, rho, g)
        t = min(want, reach)
        if t < min_advance:
            continue
        px, py = t * cx, t * cy
        if inside and visible and want == goal_dist and reach >= goal_dist:
            px, py = gx, gy
        clearance = np.inf
        for u in range(n):
            if ranges[u] < max_range - 1e-6:
                hx, hy = _point(ranges, u, step)
                clearance = min(clearance, math.hypot(px - hx, py - hy))
        cost = math.hypot(px - gx, py - gy)
        if np.isfinite(clearance):
            cost += obstacle_weight * math.exp(-(clearance - r) / obstacle_scale)
        out_wp[i, 0], out_wp[i, 1] = px, py
        out_cost[i] = cost
        if cost < best_cost:
            best, best_cost = i, cost
    return count, best, visible


@njit(cache=True)
def _escape(ranges, max_range, r, rho, gx, gy, reach, directions):
    """Where no gap serves: of ``directions`` straight runs of at most ``reach`` metres that the agent can
    make (see `_ray_clear`), the end nearest the goal; the goal itself if none can be made."""
    bx, by = gx, gy
    best = np.inf
    for k in range(directions):
        theta = 2.0 * math.pi * k / directions
        t = min(_ray_clear(ranges, max_range, r, rho, theta), reach)
        if t < 0.05:
            continue
        px, py = t * math.cos(theta), t * math.sin(theta)
        d = math.hypot(px - gx, py - gy)
        if d < best:
            best, bx, by = d, px, py
    return bx, by


@njit(cache=True)
def _plan_all(ranges, max_range, radius, goals, inflation, reduce_angle, obstacle_weight, obstacle_scale,
              min_advance, beams, kind, side_a, side_b, wp, cost, count, waypoints, found, visible):
    m = ranges.shape[0]
    ga = np.zeros(MAX_GAPS, np.int64)
    gb = np.zeros(MAX_GAPS, np.int64)
    gk = np.zeros(MAX_GAPS, np.int64)
    for i in range(m):
        c, best, vis = _plan_scan(
            ranges[i], max_range, radius[i], goals[i, 0], goals[i, 1], inflation, reduce_angle,
            obstacle_weight, obstacle_scale, min_advance, ga, gb, gk, side_a[i], side_b[i], wp[i], cost[i],
        )
        count[i] = c
        visible[i] = vis
        for j in range(c):
            beams[i, j, 0], beams[i, j, 1], kind[i, j] = ga[j], gb[j], gk[j]
        if vis:
            waypoints[i, 0], waypoints[i, 1] = goals[i, 0], goals[i, 1]
            found[i] = True
        elif best >= 0:
            waypoints[i, 0], waypoints[i, 1] = wp[i, best, 0], wp[i, best, 1]
            found[i] = True
        else:
            waypoints[i, 0], waypoints[i, 1] = _escape(
                ranges[i], max_range, radius[i], radius[i] * inflation, goals[i, 0], goals[i, 1], 1.0, 72
            )
            found[i] = False


def find_gaps(
    ranges: np.ndarray,
    goals: np.ndarray,
    radius: float | np.ndarray,
    max_range: float,
    *,
    inflation: float = 1.2,
    reduce_angle: float = 0.5 * math.pi,
    obstacle_weight: float = 1.0,
    obstacle_scale: float = 0.5,
    min_advance: float = 0.3,
) -> Gaps:
    """Gaps, per-gap waypoints and the selected waypoint of M scans [M, B] for goals [M, 2] (agent frame).

    ``radius``: the agents' radii (a number or [M]); see the module docstring for the rest.
    """
    ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    if ranges.ndim != 2 or ranges.shape[1] < 8:
        raise ValueError(f"find_gaps: ranges must be [M, B] with B >= 8 beams, got shape {ranges.shape}")
    m = ranges.shape[0]
    goals = np.ascontiguousarray(goals, dtype=np.float64).reshape(m, 2)
    radius = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), (m,)))
    if not (max_range > 0.0 and math.isfinite(max_range)):
        raise ValueError(f"find_gaps: max_range = {max_range!r}: expected a positive number")
    g = MAX_GAPS
    out = {
        "beams": np.zeros((m, g, 2), np.int64),
        "kind": np.full((m, g), -1, np.int64),
        "side_a": np.full((m, g, 2), np.nan),
        "side_b": np.full((m, g, 2), np.nan),
        "waypoint": np.full((m, g, 2), np.nan),
        "cost": np.full((m, g), np.inf),
        "count": np.zeros(m, np.int64),
        "waypoints": np.zeros((m, 2)),
        "found": np.zeros(m, bool),
        "goal_visible": np.zeros(m, bool),
    }
    _plan_all(
        ranges, float(max_range), radius, goals, float(inflation), float(reduce_angle), float(obstacle_weight),
        float(obstacle_scale), float(min_advance), out["beams"], out["kind"], out["side_a"], out["side_b"], out["waypoint"],
        out["cost"], out["count"], out["waypoints"], out["found"], out["goal_visible"],
    )
    return Gaps(**out)


def reachable(
    ranges: np.ndarray, points: np.ndarray, radius: float | np.ndarray, max_range: float, inflation: float = 1.0
) -> np.ndarray:
    """bool [M, K]: an agent of ``radius`` can move straight from scan i's origin to points [M, K, 2]
    (agent frame) keeping ``inflation`` x radius from its scan hits (those already nearer: radius);
    NaN points: False."""
    ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    m = ranges.shape[0]
    points = np.asarray(points, dtype=np.float64).reshape(m, -1, 2)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (m,))
    return _reachable_all(
        ranges, float(max_range), np.ascontiguousarray(radius), float(inflation), np.ascontiguousarray(points)
    )


@njit(cache=True)
def _reachable_all(ranges, max_range, radius, inflation, points):
    m, k = points.shape[0], points.shape[1]
    out = np.zeros((m, k), np.bool_)
    for i in range(m):
        for j in range(k):
            px, py = points[i, j, 0], points[i, j, 1]
            if np.isfinite(px) and np.isfinite(py):
                out[i, j] = _reachable(ranges[i], max_range, radius[i], radius[i] * inflation, px, py)
    return out


def farthest_reachable(
    ranges: np.ndarray, points: np.ndarray, candidates: np.ndarray, radius: float | np.ndarray, max_range: float,
    inflation: float = 1.0,
) -> np.ndarray:
    """int [M]: for each scan i, the last j with ``candidates[i, j]`` whose point [M, K, 2] is `reachable`
    (-1 where none): the last True of ``candidates & reachable(...)``, checked from the far end and only
    until one is found (the navigator wants the farthest point in sight of a plan)."""
    ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    m = ranges.shape[0]
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(m, -1, 2))
    candidates = np.ascontiguousarray(np.broadcast_to(np.asarray(candidates, dtype=np.bool_), points.shape[:2]))
    radius = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), (m,)))
    return _farthest_reachable_all(ranges, float(max_range), radius, float(inflation), points, candidates)


@njit(cache=True)
def _farthest_reachable_all(ranges, max_range, radius, inflation, points, candidates):
    m, k = points.shape[0], points.shape[1]
    out = np.full(m, -1, np.int64)
    for i in range(m):
        for j in range(k - 1, -1, -1):
            px, py = points[i, j, 0], points[i, j, 1]
            if (candidates[i, j] and np.isfinite(px) and np.isfinite(py)
                    and _reachable(ranges[i], max_range, radius[i], radius[i] * inflation, px, py)):
                out[i] = j
                break
    return out


def gap_waypoints(
    ranges: np.ndarray, goals: np.ndarray, radius: float | np.ndarray, max_range: float, **options: float
) -> tuple[np.ndarray, np.ndarray]:
    """(waypoints [M, 2], found [M]): `find_gaps`'s selected waypoints (agent frame)."""
    gaps = find_gaps(ranges, goals, radius, max_range, **options)
    return gaps.waypoints, gaps.found
