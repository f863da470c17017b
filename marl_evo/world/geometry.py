"""Batched geometry kernels: lidar, clearance to walls, swept discs, pairwise clearance.

Conventions (shared by every kernel here):

* float64 everywhere; metres and radians.
* Static geometry of environment ``e`` is a padded array of wall segments ``walls[e, :n_walls[e]]``
  with rows ``(x1, y1, x2, y2)``; rows ``>= n_walls[e]`` are padding and are never read.
* Agents are discs: ``pos [E, N, 2]``, ``radius [E, N]``, ``present [E, N]`` (bool).
* Every result for environment ``e`` depends on environment ``e``'s data only, and every work item
  (one ``(e, i)`` pair) runs the same scalar code whatever the batch size: batching environments
  together gives bit-identical results to running them one at a time.

The compiled kernels are ``numba.njit(cache=True)``; the ones that loop over many ``(e, i)`` items
use ``prange``. The public functions are thin wrappers that validate and allocate.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit, prange

__all__ = [
    "beam_directions",
    "lidar_scan",
    "lidar_scan_reference",
    "pairwise_clearance",
    "segment_distance",
    "sweep_discs",
]

_TWO_PI = 2.0 * math.pi
# Beam intervals computed from endpoint angles are widened by this many beams (1e-4 beam is about
# 1.7e-6 rad at 360 beams, far above the rounding of the angles) so that the interval is always a
# superset of the beams the exact intersection test can accept.
_ARC_MARGIN = 1e-4
# A segment whose arc seen from the origin comes out within this of pi (or of a sign inconsistent
# with the cross product) passes through, or within rounding of, the origin: every beam is tested.
_FULL_ARC_SLACK = 1e-3
# Tolerance on "does not go deeper" for a disc that starts penetrating a wall and moves along it.
_DEEPER_TOL = 1e-12


# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------


_F64 = np.dtype(np.float64)
_BOOL = np.dtype(np.bool_)


def _shape_ok(a: np.ndarray, shape: tuple) -> bool:
    got = a.shape
    if len(got) != len(shape):
        return False
    for d, s in zip(got, shape):
        if s is not None and d != s:
            return False
    return True


def _as_f64(name: str, a, shape: tuple) -> np.ndarray:
    """A C-contiguous float64 array of the given shape (None = any); real inputs are converted."""
    if type(a) is np.ndarray and a.dtype == _F64 and a.flags.c_contiguous and _shape_ok(a, shape):
        return a  # fast path: nothing to convert
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected a real array, got dtype {a.dtype}")
    if not _shape_ok(a, shape):
        raise ValueError(f"{name}: expected shape {shape} (None = any), got {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float64)


def _as_bool(name: str, a, shape: tuple) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype != _BOOL:
        raise TypeError(f"{name}: expected a bool array, got dtype {a.dtype}")
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    return a if a.flags.c_contiguous else np.ascontiguousarray(a)


@njit(cache=True, error_model="numpy")
def _counts_ok(n_walls, k_max):
    for e in range(n_walls.shape[0]):
        if n_walls[e] < 0 or n_walls[e] > k_max:
            return False
    return True


def _check_walls(walls, n_walls, E: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    walls = _as_f64("walls", walls, (E, None, 4))
    n_walls = np.asarray(n_walls)
    if n_walls.dtype.kind not in "iu":
        raise TypeError(f"n_walls: expected an integer array, got dtype {n_walls.dtype}")
    if n_walls.shape != (walls.shape[0],):
        raise ValueError(f"n_walls: expected shape ({walls.shape[0]},), got {n_walls.shape}")
    if n_walls.dtype != np.int64 or not n_walls.flags.c_contiguous:
        n_walls = np.ascontiguousarray(n_walls, dtype=np.int64)
    if not _counts_ok(n_walls, walls.shape[1]):
        raise ValueError(f"n_walls must lie in [0, {walls.shape[1]}]")
    return walls, n_walls


@lru_cache(maxsize=32)
def _beam_table(n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    ang = _TWO_PI * np.arange(n_beams, dtype=np.float64) / n_beams
    cb, sb = np.cos(ang), np.sin(ang)
    cb.flags.writeable = False
    sb.flags.writeable = False
    return cb, sb


def beam_directions(heading: float, n_beams: int) -> np.ndarray:
    """Unit directions [B, 2] of the beams of a scanner with this heading, exactly as the kernels
    compute them: the fixed table (cos, sin)(2 pi b / B) rotated by (cos, sin)(heading)."""
    cb, sb = _beam_table(int(n_beams))
    ch, sh = math.cos(heading), math.sin(heading)
    return np.stack([ch * cb - sh * sb, sh * cb + ch * sb], axis=-1)


# --------------------------------------------------------------------------------------------------
# scalar building blocks
# --------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _point_segment(px, py, x1, y1, x2, y2):
    """Squared distance from (px, py) to segment (x1, y1)-(x2, y2) and the parameter t of the nearest
    point (x1 + t (x2 - x1), y1 + t (y2 - y1)). A zero-length segment is a point (0 * inf = NaN
    clamps to t = 0).
    This is the one formula every distance here uses (scalar and vectorised loops alike)."""
    ex = x2 - x1
    ey = y2 - y1
    wx = px - x1
    wy = py - y1
    t = (wx * ex + wy * ey) * (1.0 / (ex * ex + ey * ey))
    t = t if t > 0.0 else 0.0  # noqa: FURB136 (NaN from a zero-length segment must become 0)
    t = min(t, 1.0)
    dx = wx - t * ex
    dy = wy - t * ey
    return dx * dx + dy * dy, t


# Odd polynomial for atan on [0, 1] (least-squares fit on Chebyshev nodes, max error 1.8e-6 rad);
# beam intervals are widened by _ATAN_TOL, well above that error, so they stay supersets.
_ATAN_C1 = 0.99997983
_ATAN_C3 = -0.33265542
_ATAN_C5 = 0.19366989
_ATAN_C7 = -0.11664998
_ATAN_C9 = 0.05282219
_ATAN_C11 = -0.01176997
_ATAN_TOL = 1e-4


@njit(cache=True, error_model="numpy")
def _fast_atan2(y, x):
    """atan2(y, x) to within 1.8e-6 rad (much cheaper than libm's). Only used to choose which beams
    to test, never for a range."""
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    if mx == 0.0:
        return 0.0
    a = min(ax, ay) / mx
    s = a * a
    r = ((((((_ATAN_C11 * s + _ATAN_C9) * s + _ATAN_C7) * s + _ATAN_C5) * s + _ATAN_C3) * s + _ATAN_C1)
         * a)
    if ay > ax:
        r = 0.5 * math.pi - r
    if x < 0.0:
        r = math.pi - r
    if y < 0.0:
        r = -r
    return r


@njit(cache=True, error_model="numpy")
def _beam_span(ang, arc, inv_step, n_beams):
    """Beams whose angle (relative to the heading) lies in [ang, ang + arc] widened by _ATAN_TOL rad
    and _ARC_MARGIN beams on each side, as an unwrapped index range [b0, b1] (indices >= n_beams
    wrap to index - n_beams); b1 - b0 + 1 >= n_beams means every beam."""
    margin = _ATAN_TOL * inv_step + _ARC_MARGIN
    s = ang * inv_step
    s = s - math.floor(s / n_beams) * n_beams
    b0 = math.ceil(s - margin)
    b1 = math.floor(s + arc * inv_step + margin)
    if b0 < 0:
        b0 += n_beams
        b1 += n_beams
    return b0, b1


@njit(cache=True, error_model="numpy")
def _seg_beams(out, dx, dy, b0, b1, ax, ay, bx, by):
    """Exact ray-segment intersection of beams b0..b1 (unwrapped) with segment a-b (coordinates
    relative to the origin), keeping the minimum range per beam. Beam u hits where
    t u = a + s (b - a), t >= 0, s in [0, 1]; with den = u x e the sign tests are made on the
    numerators (t = (a x e) / den, s = (a x u) / den) and one division is paid per hit."""
    n_beams = out.shape[0]
    ex = bx - ax
    ey = by - ay
    c_ae = ax * ey - ay * ex
    for bb in range(b0, b1 + 1):
        b = bb - n_beams if bb >= n_beams else bb
        ux = dx[b]
        uy = dy[b]
        den = ux * ey - uy * ex
        c_au = ax * uy - ay * ux
        if den > 0.0:
            if c_ae >= 0.0 and c_au >= 0.0 and c_au <= den:
                t = c_ae / den
                out[b] = min(out[b], t)
        elif den < 0.0:
            if c_ae <= 0.0 and c_au <= 0.0 and c_au >= den:
                t = c_ae / den
                out[b] = min(out[b], t)
        elif c_au == 0.0:
            # colinear: the beam runs along the segment; it hits the nearer end (or the origin)
            ta = ax * ux + ay * uy
            tb = bx * ux + by * uy
            lo = min(ta, tb)
            hi = max(ta, tb)
            if hi >= 0.0:
                t = max(lo, 0.0)
                out[b] = min(out[b], t)


@njit(cache=True, error_model="numpy")
def _circ_beams(out, dx, dy, b0, b1, fx, fy, rc2, c0):
    """Exact ray-circle intersection (origin outside the circle) of beams b0..b1 (unwrapped); f is
    the centre relative to the origin, c0 = |f|^2 - r^2 > 0."""
    n_beams = out.shape[0]
    for bb in range(b0, b1 + 1):
        b = bb - n_beams if bb >= n_beams else bb
        ux = dx[b]
        uy = dy[b]
        tp = ux * fx + uy * fy
        if tp <= 0.0:
            continue
        perp = ux * fy - uy * fx
        h2 = rc2 - perp * perp
        if h2 < 0.0:
            continue
        t = c0 / (tp + math.sqrt(h2))
        out[b] = min(out[b], t)


@njit(cache=True, error_model="numpy")
def _scan_one(ox, oy, heading, walls, nw, cpos, crad, cpres, self_i, cb, sb, max_range, out, dx, dy):
    """One scanner: fills out[B] with ranges (dx, dy: scratch for the beam directions)."""
    n_beams = out.shape[0]
    # origin inside (or on) another agent's disc: every beam reports 0
    for j in range(cpos.shape[0]):
        if j == self_i or not cpres[j]:
            continue
        fx = cpos[j, 0] - ox
        fy = cpos[j, 1] - oy
        if fx * fx + fy * fy <= crad[j] * crad[j]:
            for b in range(n_beams):
                out[b] = 0.0
            return
    ch = math.cos(heading)
    sh = math.sin(heading)
    for b in range(n_beams):
        dx[b] = ch * cb[b] - sh * sb[b]
        dy[b] = sh * cb[b] + ch * sb[b]
        out[b] = max_range
    inv_step = n_beams / _TWO_PI
    r2max = max_range * max_range

    for k in range(nw):
        ax = walls[k, 0] - ox
        ay = walls[k, 1] - oy
        bx = walls[k, 2] - ox
        by = walls[k, 3] - oy
        d2, _t = _point_segment(0.0, 0.0, ax, ay, bx, by)
        if d2 > r2max:
            continue
        b0 = 0
        b1 = n_beams - 1
        if not ((ax == 0.0 and ay == 0.0) or (bx == 0.0 and by == 0.0)):
            # CCW arc from a to b (or b to a): at most pi unless the origin is on the segment
            cross = ax * by - ay * bx
            ang_a = _fast_atan2(ay, ax)
            diff = _fast_atan2(by, bx) - ang_a
            if diff > math.pi:
                diff -= _TWO_PI
            elif diff <= -math.pi:
                diff += _TWO_PI
            if cross >= 0.0:
                start = ang_a
                arc = diff
            else:
                start = ang_a + diff
                arc = -diff
            if arc > -_FULL_ARC_SLACK and arc < math.pi - _FULL_ARC_SLACK:
                b0, b1 = _beam_span(start - heading, max(arc, 0.0), inv_step, n_beams)
                if b1 - b0 + 1 >= n_beams:
                    b0 = 0
                    b1 = n_beams - 1
        _seg_beams(out, dx, dy, b0, b1, ax, ay, bx, by)

    for j in range(cpos.shape[0]):
        if j == self_i or not cpres[j]:
            continue
        fx = cpos[j, 0] - ox
        fy = cpos[j, 1] - oy
        rc = crad[j]
        d2 = fx * fx + fy * fy
        rc2 = rc * rc
        c0 = d2 - rc2
        if math.sqrt(d2) - rc >= max_range:
            continue
        half = _fast_atan2(rc, math.sqrt(c0))  # asin(r / d)
        b0, b1 = _beam_span(_fast_atan2(fy, fx) - half - heading, 2.0 * half, inv_step, n_beams)
        if b1 - b0 + 1 >= n_beams:
            b0 = 0
            b1 = n_beams - 1
        _circ_beams(out, dx, dy, b0, b1, fx, fy, rc2, c0)


# Below this many scanners the thread-pool launch costs more than it saves.
_PARALLEL_MIN_SCANNERS = 4


@njit(cache=True, parallel=True, error_model="numpy")
def _lidar_kernel(origin, heading, scanners, walls, n_walls, cpos, crad, cpres, cb, sb, max_range, out):
    E, N = scanners.shape
    n_beams = cb.shape[0]
    items = np.empty(E * N, np.int64)
    count = 0
    for e in range(E):
        for i in range(N):
            if scanners[e, i]:
                items[count] = e * N + i
                count += 1
            else:
                for b in range(n_beams):
                    out[e, i, b] = max_range
    if count < _PARALLEL_MIN_SCANNERS:
        dx = np.empty(n_beams)
        dy = np.empty(n_beams)
        for q in range(count):
            e = items[q] // N
            i = items[q] - e * N
            _scan_one(origin[e, i, 0], origin[e, i, 1], heading[e, i], walls[e], n_walls[e], cpos[e],
                      crad[e], cpres[e], i, cb, sb, max_range, out[e, i], dx, dy)
    else:
        for q in prange(count):
            e = items[q] // N
            i = items[q] - e * N
            dx = np.empty(n_beams)
            dy = np.empty(n_beams)
            _scan_one(origin[e, i, 0], origin[e, i, 1], heading[e, i], walls[e], n_walls[e], cpos[e],
                      crad[e], cpres[e], i, cb, sb, max_range, out[e, i], dx, dy)


def lidar_scan(origin, heading, scanners, walls, n_walls, circ_pos, circ_radius, circ_present,
               n_beams: int, max_range: float) -> np.ndarray:
    """Batched 2-D lidar against wall segments and other agents' discs.

    Args:
        origin [E, N, 2], heading [E, N]: scanner poses.
        scanners [E, N] bool: rows that scan; other rows return max_range on every beam.
        walls [E, K, 4], n_walls [E]: wall segments (rows >= n_walls[e] are padding).
        circ_pos [E, N, 2], circ_radius [E, N], circ_present [E, N] bool: the agents' discs. Scanner
            (e, i) never sees disc (e, i) (its own); absent discs are never seen.
        n_beams: B. Beam b points at heading + 2 pi b / B (beam 0 straight ahead, counter-clockwise);
            its direction is the table (cos, sin)(2 pi b / B) rotated by the heading (see
            ``beam_directions``).
        max_range: ranges are capped here (a beam that hits nothing reads max_range).

    Returns:
        ranges [E, N, B] float64: distance from the origin to the first hit along each beam, hits
        computed exactly (ray-segment, ray-circle). A beam running along a segment (colinear) hits
        its nearer end. If the origin lies inside or on the boundary of another present agent's disc,
        every beam of that scanner reads 0. An origin on a wall segment reads 0 on the beams whose
        intersection parameter rounds to >= 0 (ill-posed; walls are not meant to contain agents).

    Segments farther than max_range (point-segment distance) and circles with centre distance -
    radius >= max_range are skipped; each remaining segment is tested only against the beams inside
    the angle its endpoints subtend (a circle: atan2 +- asin(r / d)), with wrap-around handled.
    """
    origin = _as_f64("origin", origin, (None, None, 2))
    E, N = origin.shape[:2]
    heading = _as_f64("heading", heading, (E, N))
    scanners = _as_bool("scanners", scanners, (E, N))
    walls, n_walls = _check_walls(walls, n_walls, E)
    circ_pos = _as_f64("circ_pos", circ_pos, (E, N, 2))
    circ_radius = _as_f64("circ_radius", circ_radius, (E, N))
    circ_present = _as_bool("circ_present", circ_present, (E, N))
    n_beams = int(n_beams)
    if n_beams < 1:
        raise ValueError("n_beams must be >= 1")
    max_range = float(max_range)
    if not max_range > 0.0:
        raise ValueError("max_range must be > 0")
    cb, sb = _beam_table(n_beams)
    out = np.empty((E, N, n_beams))
    _lidar_kernel(origin, heading, scanners, walls, n_walls, circ_pos, circ_radius, circ_present, cb, sb,
                  max_range, out)
    return out


# --------------------------------------------------------------------------------------------------
# brute-force reference (numpy, every beam against every primitive)
# --------------------------------------------------------------------------------------------------


def lidar_scan_reference(origin, heading, scanners, walls, n_walls, circ_pos, circ_radius, circ_present,
                         n_beams: int, max_range: float, dtype=np.float64) -> np.ndarray:
    """The same lidar as ``lidar_scan``, brute force in numpy: every beam against every segment and
    circle, no culling, same formulas (float64 agrees with the kernel to rounding). With
    dtype=np.float32 it is the cheap vectorised baseline the benchmark compares with."""
    origin = np.asarray(origin, np.float64)
    E, N = origin.shape[:2]
    heading = np.asarray(heading, np.float64)
    scanners = np.asarray(scanners, bool)
    walls = np.asarray(walls, np.float64)
    n_walls = np.asarray(n_walls, np.int64)
    circ_pos = np.asarray(circ_pos, np.float64)
    circ_radius = np.asarray(circ_radius, np.float64)
    circ_present = np.asarray(circ_present, bool)
    out = np.full((E, N, n_beams), max_range, dtype=np.float64)
    for e in range(E):
        w = walls[e, : n_walls[e]]
        for i in range(N):
            if scanners[e, i]:
                others = circ_present[e].copy()
                others[i] = False
                out[e, i] = _reference_one(origin[e, i], heading[e, i], w, circ_pos[e][others],
                                           circ_radius[e][others], n_beams, max_range, dtype)
    return out


def _reference_one(o, heading, w, cpos, crad, n_beams, max_range, dtype):
    f = cpos - o
    if np.any((f * f).sum(axis=1) <= crad * crad):
        return np.zeros(n_beams)
    d = beam_directions(heading, n_beams).astype(dtype)
    ux, uy = d[:, 0:1], d[:, 1:2]  # [B, 1]
    rng = np.full(n_beams, max_range, dtype=dtype)
    big = dtype(np.inf)
    if len(w):
        ax = (w[:, 0] - o[0]).astype(dtype)[None, :]
        ay = (w[:, 1] - o[1]).astype(dtype)[None, :]
        bx = (w[:, 2] - o[0]).astype(dtype)[None, :]
        by = (w[:, 3] - o[1]).astype(dtype)[None, :]
        ex, ey = bx - ax, by - ay
        den = ux * ey - uy * ex
        c_ae = ax * ey - ay * ex
        c_au = ax * uy - ay * ux
        hit = ((den > 0) & (c_ae >= 0) & (c_au >= 0) & (c_au <= den)) | (
            (den < 0) & (c_ae <= 0) & (c_au <= 0) & (c_au >= den))
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = np.where(hit, c_ae / den, big)
        ta, tb = ax * ux + ay * uy, bx * ux + by * uy
        lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
        col = (den == 0) & (c_au == 0) & (hi >= 0)
        tt = np.where(col, np.maximum(lo, 0), tt)
        rng = np.minimum(rng, tt.min(axis=1))
    if len(crad):
        fx = f[:, 0].astype(dtype)[None, :]
        fy = f[:, 1].astype(dtype)[None, :]
        rc2 = (crad * crad).astype(dtype)[None, :]
        c0 = fx * fx + fy * fy - rc2
        tp = ux * fx + uy * fy
        perp = ux * fy - uy * fx
        h2 = rc2 - perp * perp
        ok = (tp > 0) & (h2 >= 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            tc = np.where(ok, c0 / (tp + np.sqrt(np.where(ok, h2, 0))), big)
        rng = np.minimum(rng, tc.min(axis=1))
    return rng.astype(np.float64)


# --------------------------------------------------------------------------------------------------
# distance to walls
# --------------------------------------------------------------------------------------------------


# Work items of the wall-distance kernels: (environment, block of up to _BLOCK agents). Each item
# copies its environment's walls into a structure-of-arrays scratch once, so the inner loop over
# walls is contiguous and vectorises.
_BLOCK = 32


@njit(cache=True, error_model="numpy")
def _load_walls(walls, e, nw, soa):
    """soa[0..4, :nw] = x1, y1, x2 - x1, y2 - y1, 1 / |x2 - x1, y2 - y1|^2 of environment e's walls."""
    for k in range(nw):
        x1 = walls[e, k, 0]
        y1 = walls[e, k, 1]
        ex = walls[e, k, 2] - x1
        ey = walls[e, k, 3] - y1
        soa[0, k] = x1
        soa[1, k] = y1
        soa[2, k] = ex
        soa[3, k] = ey
        soa[4, k] = 1.0 / (ex * ex + ey * ey)


@njit(cache=True, error_model="numpy")
def _wall_d2(px, py, soa, nw, d2):
    """d2[k] = squared distance from (px, py) to wall k (the _point_segment formula, vectorised)."""
    for k in range(nw):
        ex = soa[2, k]
        ey = soa[3, k]
        wx = px - soa[0, k]
        wy = py - soa[1, k]
        t = (wx * ex + wy * ey) * soa[4, k]
        t = t if t > 0.0 else 0.0  # noqa: FURB136 (NaN from a zero-length segment must become 0)
        t = min(t, 1.0)
        dx = wx - t * ex
        dy = wy - t * ey
        d2[k] = dx * dx + dy * dy


@njit(cache=True, error_model="numpy")
def _min_index(d2, nw):
    """(min, first index of the min) of d2[:nw]; (inf, -1) if nw == 0. Four running minima break
    the dependency chain (the minimum does not depend on the order)."""
    m0 = np.inf
    m1 = np.inf
    m2 = np.inf
    m3 = np.inf
    k = 0
    while k + 4 <= nw:
        m0 = min(m0, d2[k])
        m1 = min(m1, d2[k + 1])
        m2 = min(m2, d2[k + 2])
        m3 = min(m3, d2[k + 3])
        k += 4
    while k < nw:
        m0 = min(m0, d2[k])
        k += 1
    best = min(min(m0, m1), min(m2, m3))
    for k in range(nw):
        if d2[k] == best:
            return best, k
    return best, -1


# Below this many point-wall pairs a call runs on the calling thread: the thread-pool launch would
# cost more than the work (and much more when the machine is busy).
_PARALLEL_MIN_PAIRS = 20000


@njit(cache=True, error_model="numpy")
def _segment_distance_item(item, n_blocks, points, walls, n_walls, dist, nearest):
    N = points.shape[1]
    K = walls.shape[1]
    e = item // n_blocks
    i0 = (item - e * n_blocks) * _BLOCK
    nw = n_walls[e]
    soa = np.empty((5, K))
    d2 = np.empty(K)
    _load_walls(walls, e, nw, soa)
    for i in range(i0, min(N, i0 + _BLOCK)):
        px = points[e, i, 0]
        py = points[e, i, 1]
        _wall_d2(px, py, soa, nw, d2)
        best, k = _min_index(d2, nw)
        if k < 0:
            dist[e, i] = np.inf
            nearest[e, i, 0] = np.nan
            nearest[e, i, 1] = np.nan
        else:
            _d2, t = _point_segment(px, py, walls[e, k, 0], walls[e, k, 1], walls[e, k, 2], walls[e, k, 3])
            dist[e, i] = math.sqrt(best)
            nearest[e, i, 0] = soa[0, k] + t * soa[2, k]
            nearest[e, i, 1] = soa[1, k] + t * soa[3, k]


@njit(cache=True, parallel=True, error_model="numpy")
def _segment_distance_kernel(points, walls, n_walls, dist, nearest):
    E, N = points.shape[:2]
    n_blocks = (N + _BLOCK - 1) // _BLOCK
    if E * N * walls.shape[1] < _PARALLEL_MIN_PAIRS:
        for item in range(E * n_blocks):
            _segment_distance_item(item, n_blocks, points, walls, n_walls, dist, nearest)
    else:
        for item in prange(E * n_blocks):
            _segment_distance_item(item, n_blocks, points, walls, n_walls, dist, nearest)


def segment_distance(points, walls, n_walls) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point [E, N, 2] to the nearest wall segment of its environment and the
    nearest point on it: (dist [E, N], nearest [E, N, 2]). The clearance of a disc to the static
    geometry is dist - radius. With no walls (n_walls[e] == 0): dist = inf, nearest = NaN."""
    points = _as_f64("points", points, (None, None, 2))
    E, N = points.shape[:2]
    walls, n_walls = _check_walls(walls, n_walls, E)
    dist = np.empty((E, N))
    nearest = np.empty((E, N, 2))
    _segment_distance_kernel(points, walls, n_walls, dist, nearest)
    return dist, nearest


# --------------------------------------------------------------------------------------------------
# swept discs (continuous collision against walls)
# --------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _capsule_entry(sx, sy, vx, vy, x1, y1, x2, y2, rad):
    """First t >= 0 at which s + t v enters the capsule {p : dist(p, segment) <= rad}, for a start
    the caller found outside it; inf if never. The capsule is the union of the two end discs and
    the side slab. A start that rounds to inside one of the parts (it is then within rounding of
    the boundary) gives 0 if the motion goes inwards, so rounding can never let a path through."""
    vv = vx * vx + vy * vy
    best = np.inf
    r2 = rad * rad
    for q in range(2):
        px = x1 if q == 0 else x2
        py = y1 if q == 0 else y2
        fx = sx - px
        fy = sy - py
        c = fx * fx + fy * fy - r2
        b = fx * vx + fy * vy
        if b < 0.0:
            if c <= 0.0:
                return 0.0
            disc = b * b - vv * c
            if disc >= 0.0:
                t = c / (-b + math.sqrt(disc))
                best = min(best, t)
    ex = x2 - x1
    ey = y2 - y1
    ll = ex * ex + ey * ey
    if ll > 0.0:
        length = math.sqrt(ll)
        nx = -ey / length
        ny = ex / length
        h0 = (sx - x1) * nx + (sy - y1) * ny
        hv = vx * nx + vy * ny
        if h0 < 0.0:
            h0 = -h0
            hv = -hv
        if hv < 0.0:
            if h0 > rad:
                t = (h0 - rad) / (-hv)
                if t < best:
                    qx = sx + t * vx - x1
                    qy = sy + t * vy - y1
                    u = (qx * ex + qy * ey) / ll
                    if u >= 0.0 and u <= 1.0:
                        best = t
            else:
                u = ((sx - x1) * ex + (sy - y1) * ey) / ll
                if u >= 0.0 and u <= 1.0:
                    return 0.0
    return best


@njit(cache=True, error_model="numpy")
def _sweep_one(sx, sy, vx, vy, r, walls, e, soa, nw, skin, d2, cand):
    """frac for one disc; soa/d2/cand: scratch holding environment e's walls (see _load_walls)."""
    if vx == 0.0 and vy == 0.0:
        return 1.0
    vlen = math.sqrt(vx * vx + vy * vy)
    # walls the disc cannot reach during this move (start distance beyond r + skin + |disp|, with a
    # margin far above rounding) neither block it nor need checking at the end
    reach = (r + skin + vlen) * (1.0 + 1e-9) + 1e-9
    reach2 = reach * reach
    _wall_d2(sx, sy, soa, nw, d2)
    nc = 0
    for k in range(nw):
        if d2[k] <= reach2:
            cand[nc] = k
            nc += 1
    tmin = 1.0
    for c in range(nc):
        k = cand[c]
        x1 = walls[e, k, 0]
        y1 = walls[e, k, 1]
        x2 = walls[e, k, 2]
        y2 = walls[e, k, 3]
        _d2, t = _point_segment(sx, sy, x1, y1, x2, y2)
        d0 = math.sqrt(_d2)
        if d0 > r + skin:
            tk = _capsule_entry(sx, sy, vx, vy, x1, y1, x2, y2, r + skin)
        else:
            qx = x1 + t * (x2 - x1)
            qy = y1 + t * (y2 - y1)
            if vx * (sx - qx) + vy * (sy - qy) >= 0.0:
                continue  # moving away or along: distance to this wall never decreases (convexity)
            if d0 > r:
                # inside the skin, approaching: may close half the remaining gap
                target = 0.5 * (r + d0)
                if target < d0 and target >= r:
                    tk = _capsule_entry(sx, sy, vx, vy, x1, y1, x2, y2, target)
                else:
                    tk = 0.0
            else:
                tk = 0.0  # touching or penetrating and moving in: blocked
        if tk < tmin:
            tmin = tk
            if tmin <= 0.0:
                return 0.0
    # check the end position with the distance formula segment_distance uses; halve until it passes
    frac = tmin
    for _ in range(64):
        ex_ = sx + frac * vx
        ey_ = sy + frac * vy
        ok = True
        for c in range(nc):
            k = cand[c]
            w0 = walls[e, k, 0]
            w1 = walls[e, k, 1]
            w2 = walls[e, k, 2]
            w3 = walls[e, k, 3]
            d0 = math.sqrt(_point_segment(sx, sy, w0, w1, w2, w3)[0])
            d1 = math.sqrt(_point_segment(ex_, ey_, w0, w1, w2, w3)[0])
            if d0 > r:
                if not d1 >= r:
                    ok = False
                    break
            elif d1 < d0 - _DEEPER_TOL * (1.0 + d0):
                ok = False
                break
        if ok:
            return frac
        frac *= 0.5
    return 0.0


@njit(cache=True, error_model="numpy")
def _sweep_item(item, n_blocks, start, disp, radius, movers, walls, n_walls, skin, frac):
    N = movers.shape[1]
    K = walls.shape[1]
    e = item // n_blocks
    i0 = (item - e * n_blocks) * _BLOCK
    nw = n_walls[e]
    soa = np.empty((5, K))
    d2 = np.empty(K)
    cand = np.empty(K, np.int64)
    _load_walls(walls, e, nw, soa)
    for i in range(i0, min(N, i0 + _BLOCK)):
        if movers[e, i]:
            frac[e, i] = _sweep_one(start[e, i, 0], start[e, i, 1], disp[e, i, 0], disp[e, i, 1],
                                    radius[e, i], walls, e, soa, nw, skin, d2, cand)
        else:
            frac[e, i] = 1.0


@njit(cache=True, parallel=True, error_model="numpy")
def _sweep_kernel(start, disp, radius, movers, walls, n_walls, skin, frac):
    E, N = movers.shape
    n_blocks = (N + _BLOCK - 1) // _BLOCK
    if E * N * walls.shape[1] < _PARALLEL_MIN_PAIRS:
        for item in range(E * n_blocks):
            _sweep_item(item, n_blocks, start, disp, radius, movers, walls, n_walls, skin, frac)
    else:
        for item in prange(E * n_blocks):
            _sweep_item(item, n_blocks, start, disp, radius, movers, walls, n_walls, skin, frac)


def sweep_discs(start, disp, radius, movers, walls, n_walls, skin: float = 1e-6) -> np.ndarray:
    """Continuous collision of moving discs against the walls: frac [E, N] in [0, 1] such that disc
    (e, i) moving from start to start + frac * disp never overlaps a wall.

    Per wall, with d0 the start's distance to the segment and r the disc radius:

    * d0 > r + skin: the centre path is swept against the segment's capsule of radius r + skin
      (exact ray-capsule entry), so a blocked disc stops about ``skin`` short of contact;
    * d0 <= r + skin (touching, within the skin, or penetrating): motion that does not decrease the
      distance to this wall (moving away or along it) is not limited by it at all (the distance to
      a convex set is convex along a line, so it never decreases later either); motion that
      decreases it is blocked (frac 0) if d0 <= r, and may close half the remaining gap if
      r < d0 <= r + skin.

    The result is checked at the end position with the same point-segment distance that
    ``segment_distance`` uses (and halved until it passes): every wall that started at distance
    > r ends at distance >= r (so ``segment_distance - radius >= 0`` holds exactly for a disc that
    started clear), and a wall the disc already penetrated gets no closer (to 1e-12 relative).
    Non-movers and zero displacements get 1.0.
    """
    start = _as_f64("start", start, (None, None, 2))
    E, N = start.shape[:2]
    disp = _as_f64("disp", disp, (E, N, 2))
    radius = _as_f64("radius", radius, (E, N))
    movers = _as_bool("movers", movers, (E, N))
    walls, n_walls = _check_walls(walls, n_walls, E)
    skin = float(skin)
    if not skin >= 0.0:
        raise ValueError("skin must be >= 0")
    frac = np.empty((E, N))
    _sweep_kernel(start, disp, radius, movers, walls, n_walls, skin, frac)
    return frac


# --------------------------------------------------------------------------------------------------
# agent-agent clearance
# --------------------------------------------------------------------------------------------------


def pairwise_clearance(pos, radius, present) -> np.ndarray:
    """Centre distance minus both radii, [E, N, N]; +inf on the diagonal and in every row and
    column of an absent agent."""
    pos = _as_f64("pos", pos, (None, None, 2))
    E, N = pos.shape[:2]
    radius = _as_f64("radius", radius, (E, N))
    present = _as_bool("present", present, (E, N))
    dx = pos[:, :, None, 0] - pos[:, None, :, 0]
    dy = pos[:, :, None, 1] - pos[:, None, :, 1]
    clr = np.hypot(dx, dy) - (radius[:, :, None] + radius[:, None, :])  # symmetric bit for bit
    idx = np.arange(N)
    clr[:, idx, idx] = np.inf
    valid = present[:, :, None] & present[:, None, :]
    clr[~valid] = np.inf
    return clr
