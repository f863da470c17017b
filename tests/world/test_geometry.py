"""The geometry kernels against exact and independent references.

* segment_distance / collision: python-fcl (StaticOracle), the exact oracle.
* lidar_scan: a brute-force numpy scan with the same formulas (to 1e-9) and shapely, beam by beam
  (to 1e-6), on random scenes and on the awkward cases (seams, endpoints, near walls, discs over the
  origin).
* batch invariance: a batched call gives, bit for bit, what each environment gives alone.
* sweep_discs: never ends inside a wall, never tunnels, lets touching discs move away, and is 1 when
  nothing is in the way.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fcl_oracle import StaticOracle  # tests/world/fcl_oracle.py: the exact references live with the tests
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely_reference import lidar_scan_shapely

from marl_evo.world import geometry as geo

# --------------------------------------------------------------------------------------------------
# scene generators
# --------------------------------------------------------------------------------------------------


def random_walls(rng: np.random.Generator, k: int, extent: float = 6.0) -> np.ndarray:
    """k wall segments: free, axis-aligned, polyline chains (shared endpoints) and, now and then, a
    zero-length one."""
    segs = []
    while len(segs) < k:
        kind = rng.integers(4)
        p = rng.uniform(-extent, extent, 2)
        if kind == 0:
            q = p + rng.uniform(0.05, 6.0) * _unit(rng.uniform(-np.pi, np.pi))
            segs.append([*p, *q])
        elif kind == 1:
            d = [(1, 0), (-1, 0), (0, 1), (0, -1)][rng.integers(4)]
            q = p + rng.uniform(0.05, 6.0) * np.array(d, dtype=float)
            segs.append([*p, *q])
        elif kind == 2:
            for _ in range(rng.integers(2, 6)):
                q = p + rng.uniform(0.2, 2.5) * _unit(rng.uniform(-np.pi, np.pi))
                segs.append([*p, *q])
                p = q
        elif rng.random() < 0.3:
            segs.append([*p, *p])
    return np.array(segs[:k], dtype=np.float64).reshape(k, 4)


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def pad_walls(wall_list: list[np.ndarray], k_max: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stack per-environment wall arrays into [E, K, 4]; the padding is NaN, so a kernel that read
    it would return NaN."""
    k_max = max([len(w) for w in wall_list] + [1]) if k_max is None else k_max
    walls = np.full((len(wall_list), k_max, 4), np.nan)
    for e, w in enumerate(wall_list):
        walls[e, : len(w)] = w
    return walls, np.array([len(w) for w in wall_list], dtype=np.int64)


def random_scene(seed: int, E: int = 4, N: int = 6, k_max: int = 40):
    rng = np.random.default_rng(seed)
    wall_list = [random_walls(rng, int(rng.integers(0, k_max + 1))) for _ in range(E)]
    walls, n_walls = pad_walls(wall_list, k_max)
    pos = rng.uniform(-6.0, 6.0, (E, N, 2))
    radius = rng.uniform(0.1, 0.6, (E, N))
    present = rng.random((E, N)) < 0.8
    heading = rng.uniform(-4.0, 4.0, (E, N))
    special = np.array([0.0, np.pi, -np.pi, np.pi / 2, 2 * np.pi, 17 * np.pi])
    pick = rng.random((E, N)) < 0.3
    heading[pick] = rng.choice(special, pick.sum())
    return walls, n_walls, pos, heading, radius, present


def scan_all(pos, heading, scanners, walls, n_walls, radius, present, B, R):
    return geo.lidar_scan(pos, heading, scanners, walls, n_walls, pos, radius, present, B, R)


def ref_all(pos, heading, scanners, walls, n_walls, radius, present, B, R):
    return geo.lidar_scan_reference(pos, heading, scanners, walls, n_walls, pos, radius, present, B, R)


def shapely_one(pos, heading, walls, n_walls, radius, present, e, i, B, R):
    others = present[e].copy()
    others[i] = False
    return lidar_scan_shapely(pos[e, i], heading[e, i], walls[e, : n_walls[e]], pos[e][others],
                              radius[e][others], B, R)


# --------------------------------------------------------------------------------------------------
# segment_distance and the fcl oracle
# --------------------------------------------------------------------------------------------------


def _numpy_segment_distance(p, w):
    a, b = w[:, :2], w[:, 2:]
    e = b - a
    ee = (e * e).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(((p - a) * e).sum(1) / ee, 0.0, 1.0)
    t = np.where(ee > 0, t, 0.0)
    q = a + t[:, None] * e
    d = np.hypot(*(p - q).T)
    return d.min(), q[d.argmin()]


def test_segment_distance_matches_fcl_on_clear_queries():
    rng = np.random.default_rng(1)
    checked = 0
    for s in range(12):
        w = random_walls(rng, int(rng.integers(1, 30)))
        oracle = StaticOracle(w)
        pts = rng.uniform(-8, 8, (1, 150, 2))
        rad = rng.uniform(0.05, 0.8, 150)
        dist, nearest = geo.segment_distance(pts, w[None], np.array([len(w)]))
        for i in range(150):
            clearance = dist[0, i] - rad[i]
            if clearance <= 1e-6:
                continue
            assert abs(clearance - oracle.distance(pts[0, i], rad[i])) < 1e-6
            assert not oracle.collides(pts[0, i], rad[i])
            d_np, _ = _numpy_segment_distance(pts[0, i], w)
            assert abs(d_np - dist[0, i]) < 1e-12
            # the nearest point is at that distance and on a wall
            assert abs(np.hypot(*(pts[0, i] - nearest[0, i])) - dist[0, i]) < 1e-12
            d_on, _ = _numpy_segment_distance(nearest[0, i], w)
            assert d_on < 1e-12
            checked += 1
    assert checked >= 1000


def test_collides_and_penetration_agree_with_fcl():
    rng = np.random.default_rng(2)
    n_pen = 0
    for s in range(8):
        w = random_walls(rng, int(rng.integers(1, 25)), extent=3.0)
        oracle = StaticOracle(w)
        pts = rng.uniform(-4, 4, (1, 100, 2))
        rad = rng.uniform(0.1, 1.0, 100)
        dist, _ = geo.segment_distance(pts, w[None], np.array([len(w)]))
        for i in range(100):
            clearance = dist[0, i] - rad[i]
            if abs(clearance) < 1e-9:
                continue
            assert oracle.collides(pts[0, i], rad[i]) == (clearance < 0)
            assert abs(oracle.distance(pts[0, i], rad[i]) - clearance) < 1e-6
            n_pen += clearance < 0
    assert n_pen > 100


def test_oracle_touching_and_degenerate_segment():
    oracle = StaticOracle(np.array([[0.0, 0.0, 2.0, 0.0], [5.0, 5.0, 5.0, 5.0]]))
    assert oracle.collides((1.0, 0.5), 0.5)  # exactly touching counts as a collision in fcl
    assert oracle.distance((1.0, 0.5), 0.5) == pytest.approx(0.0, abs=1e-12)
    assert not oracle.collides((1.0, 0.5 + 1e-9), 0.5)
    assert oracle.distance((5.0, 6.0), 0.25) == pytest.approx(0.75, abs=1e-12)  # zero-length wall
    assert oracle.distance((5.0, 5.1), 0.25) == pytest.approx(-0.15, abs=1e-12)
    assert StaticOracle(np.zeros((0, 4))).distance((0, 0), 1.0) == math.inf


def test_segment_distance_no_walls_and_padding():
    pts = np.zeros((2, 3, 2))
    walls = np.full((2, 5, 4), np.nan)
    walls[1, 0] = [1.0, -1.0, 1.0, 1.0]
    dist, nearest = geo.segment_distance(pts, walls, np.array([0, 1]))
    assert np.all(np.isinf(dist[0])) and np.all(np.isnan(nearest[0]))
    np.testing.assert_array_equal(dist[1], 1.0)
    np.testing.assert_array_equal(nearest[1], [[1.0, 0.0]] * 3)


# --------------------------------------------------------------------------------------------------
# lidar
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("n_beams", [360, 37, 1, 2])
def test_lidar_matches_bruteforce_random(seed, n_beams):
    walls, n_walls, pos, heading, radius, present = random_scene(seed)
    scanners = np.random.default_rng(seed + 100).random(present.shape) < 0.6
    R = [3.0, 8.0, 30.0][seed % 3]
    got = scan_all(pos, heading, scanners, walls, n_walls, radius, present, n_beams, R)
    want = ref_all(pos, heading, scanners, walls, n_walls, radius, present, n_beams, R)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert np.all(got[~scanners] == R)
    assert np.all((got >= 0) & (got <= R))


@pytest.mark.parametrize("seed", range(4))
def test_lidar_matches_shapely_random(seed):
    walls, n_walls, pos, heading, radius, present = random_scene(seed + 50, E=3, N=5, k_max=30)
    B, R = 120, 7.0
    scanners = np.zeros(present.shape, bool)
    scanners[:, :2] = True
    got = scan_all(pos, heading, scanners, walls, n_walls, radius, present, B, R)
    for e in range(3):
        for i in range(2):
            want = shapely_one(pos, heading, walls, n_walls, radius, present, e, i, B, R)
            np.testing.assert_allclose(got[e, i], want, rtol=0, atol=1e-6)


def _one_env(walls, origin, heading, discs=()):
    """Arrays for one environment, one scanner (agent 0) at origin, discs (x, y, r) as agents 1..."""
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    n = 1 + len(discs)
    pos = np.zeros((1, n, 2))
    pos[0, 0] = origin
    radius = np.full((1, n), 0.3)
    for j, (x, y, r) in enumerate(discs):
        pos[0, j + 1] = (x, y)
        radius[0, j + 1] = r
    heading_a = np.full((1, n), float(heading))
    present = np.ones((1, n), bool)
    scanners = np.zeros((1, n), bool)
    scanners[0, 0] = True
    w, nw = pad_walls([walls], max(1, len(walls)))
    return pos, heading_a, scanners, w, nw, radius, present


def _check_all_refs(walls, origin, heading, discs=(), B=360, R=10.0, shapely_too=True):
    pos, hd, sc, w, nw, rad, pres = _one_env(walls, origin, heading, discs)
    got = scan_all(pos, hd, sc, w, nw, rad, pres, B, R)[0, 0]
    want = ref_all(pos, hd, sc, w, nw, rad, pres, B, R)[0, 0]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    if shapely_too:
        np.testing.assert_allclose(got, shapely_one(pos, hd, w, nw, rad, pres, 0, 0, B, R), rtol=0, atol=1e-6)
    return got


def test_lidar_beam_order_and_basic_ranges():
    # a square room 4 m across, scanner off-centre, heading 0: beam 0 looks at +x, beam B/4 at +y
    room = [[-2, -2, 2, -2], [2, -2, 2, 2], [2, 2, -2, 2], [-2, 2, -2, -2]]
    r = _check_all_refs(room, (0.5, 0.0), 0.0, B=8)
    np.testing.assert_allclose(r[[0, 2, 4, 6]], [1.5, 2.0, 2.5, 2.0], atol=1e-12)
    np.testing.assert_allclose(r[1], 1.5 * math.sqrt(2), atol=1e-12)
    r = _check_all_refs(room, (0.5, 0.0), np.pi / 2, B=8)  # beam 0 now looks at +y
    np.testing.assert_allclose(r[[0, 2, 4, 6]], [2.0, 2.5, 2.0, 1.5], atol=1e-12)
    r = _check_all_refs(room, (0.0, 0.0), 0.0, B=4, R=1.0)  # capped
    np.testing.assert_array_equal(r, 1.0)


@pytest.mark.parametrize("heading", [0.0, np.pi, -np.pi, np.pi / 2, 1e-12, -1e-12, 3.0, 2 * np.pi * 5 / 360])
def test_lidar_segments_across_seams(heading):
    # behind the agent (across atan2's +-pi seam), in front (across beam 0 / beam B-1) and a long
    # wall that spans almost pi
    walls = [[-2.0, 1.0, -2.0, -1.0], [2.0, -1.0, 2.0, 1.0], [-1.5, -0.2, -1.5, 0.2], [1.0, 0.001, 1.0, -0.001],
             [-50.0, 3.0, 50.0, 3.0], [-3.0, -0.5, 3.0, -0.6]]
    r = _check_all_refs(walls, (0.0, 0.0), heading)
    assert np.all(r < 10.0)
    _check_all_refs(walls, (0.0, 0.0), heading, B=361)
    _check_all_refs(walls, (1e-3, -1e-3), heading, B=90)


def test_lidar_random_headings_and_seams_many():
    rng = np.random.default_rng(7)
    walls = [[-2.0, 1.0, -2.0, -1.0], [2.0, -1.0, 2.0, 1.0], [-2.0, 0.0, -1.0, 0.0], [0.5, 0.0, 3.0, 0.0]]
    for _ in range(40):
        _check_all_refs(walls, rng.normal(0, 0.05, 2), rng.uniform(-10, 10), B=int(rng.integers(3, 400)),
                        shapely_too=False)


def test_lidar_beams_through_endpoints():
    # exact: heading 0 makes beam 0 exactly (1, 0)
    walls = [[3.0, 1.0, 3.0, 0.0], [3.0, 0.0, 4.0, -1.0],  # a corner vertex on beam 0
             [-3.0, 0.0, -3.0, 2.0],  # a lone endpoint on beam B/2 (not exact: brute force only)
             [0.0, 5.0, 0.0, 6.0]]  # a segment colinear with beam B/4 (direction not exact)
    r = _check_all_refs(walls, (0.0, 0.0), 0.0, B=4, shapely_too=False)
    assert r[0] == 3.0
    r = _check_all_refs([[3.0, 0.0, 3.0, 2.0]], (0.0, 0.0), 0.0, B=4)
    assert r[0] == 3.0  # lone endpoint, exactly on beam 0
    r = _check_all_refs([[3.0, 0.0, 5.0, 0.0]], (0.0, 0.0), 0.0, B=4)
    assert r[0] == 3.0  # colinear with beam 0: the near end
    r = _check_all_refs([[5.0, 0.0, 3.0, 0.0]], (0.0, 0.0), 0.0, B=4)
    assert r[0] == 3.0
    # polylines whose vertices lie on beam directions (to rounding), many beams
    rng = np.random.default_rng(3)
    for _ in range(20):
        B = int(rng.integers(8, 400))
        heading = rng.uniform(-4, 4)
        dirs = geo.beam_directions(heading, B)
        o = rng.uniform(-1, 1, 2)
        idx = np.sort(rng.choice(B, 6, replace=False))
        verts = o + rng.uniform(0.5, 8.0, (6, 1)) * dirs[idx]
        segs = np.concatenate([verts[:-1], verts[1:]], axis=1)
        lone = np.concatenate([verts[:2], verts[:2] + rng.normal(0, 1, (2, 2))], axis=1)
        _check_all_refs(np.concatenate([segs, lone]), o, heading, B=B, shapely_too=False)


def test_lidar_origin_near_and_on_walls():
    wall = [[-5.0, 0.0, 5.0, 0.0]]
    for gap in [1e-3, 1e-6, 1e-9]:
        r = _check_all_refs(wall, (0.3, gap), 0.2)
        assert gap * (1 - 1e-9) <= r.min() <= gap / math.cos(math.pi / 360)  # beams 1 degree apart
    # on the wall's line, outside the wall (colinear beam 0 at heading 0 hits the near end)
    r = _check_all_refs(wall, (-7.0, 0.0), 0.0)
    assert r[0] == 2.0
    # on the wall itself: every beam reads 0
    r = _check_all_refs(wall, (1.0, 0.0), 0.0, shapely_too=False)
    np.testing.assert_array_equal(r, 0.0)
    r = _check_all_refs(wall, (5.0, 0.0), 0.7, shapely_too=False)  # on an endpoint
    np.testing.assert_array_equal(r, 0.0)
    # near a corner
    corner = [[0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 4.0]]
    _check_all_refs(corner, (1e-7, 1e-7), 1.0)
    _check_all_refs(corner, (1e-7, 1e-7), 1.0, B=7)


def test_lidar_circles():
    walls = [[-5.0, -5.0, 5.0, -5.0]]
    # origin inside another agent's disc: all zeros (in the kernel and in both references)
    r = _check_all_refs(walls, (0.0, 0.0), 0.0, discs=[(0.2, 0.0, 0.5), (3.0, 0.0, 0.5)])
    np.testing.assert_array_equal(r, 0.0)
    # exactly on the boundary counts as inside
    r = _check_all_refs(walls, (0.0, 0.0), 0.0, discs=[(0.5, 0.0, 0.5)])
    np.testing.assert_array_equal(r, 0.0)
    # a disc just clear of the origin, a tangent one, one behind the seam, one out of range
    discs = [(0.0, 0.51, 0.5), (3.0, 1.0, 1.0), (-2.0, 0.0, 0.4), (20.0, 0.0, 1.0), (9.9, 0.0, 0.5)]
    r = _check_all_refs(walls, (0.0, 0.0), 0.0, discs=discs)
    assert r[0] == pytest.approx(3.0, abs=1e-12)  # beam 0 is tangent to the disc at (3, 1), r = 1
    assert r[90] == pytest.approx(0.01, abs=1e-12)
    assert r[180] == pytest.approx(1.6, abs=1e-12)
    # the scanner's own disc and absent discs are not seen
    pos, hd, sc, w, nw, rad, pres = _one_env(walls, (0.0, 0.0), 0.0, discs=[(2.0, 0.0, 0.5)])
    rad[0, 0] = 3.0  # own disc would contain the other and the origin
    r = scan_all(pos, hd, sc, w, nw, rad, pres, 4, 10.0)[0, 0]
    assert r[0] == pytest.approx(1.5)
    pres[0, 1] = False
    r = scan_all(pos, hd, sc, w, nw, rad, pres, 4, 10.0)[0, 0]
    assert r[0] == 10.0


def test_lidar_dense_discs_vs_references():
    rng = np.random.default_rng(11)
    for _ in range(5):
        discs = [(*rng.uniform(-6, 6, 2), rng.uniform(0.1, 1.0)) for _ in range(12)]
        o = rng.uniform(-6, 6, 2)
        if any(np.hypot(x - o[0], y - o[1]) <= r for x, y, r in discs):
            continue
        _check_all_refs(random_walls(rng, 10), o, rng.uniform(-4, 4), discs=discs, B=90, R=9.0)


def test_lidar_all_scanners_same_as_one_at_a_time():
    """The parallel path (many scanners) and the serial path (few) give the same bits."""
    walls, n_walls, pos, heading, radius, present = random_scene(21, E=3, N=6)
    B, R = 180, 8.0
    every = np.ones(present.shape, bool)
    got = scan_all(pos, heading, every, walls, n_walls, radius, present, B, R)
    for e in range(3):
        for i in range(6):
            one = np.zeros_like(every)
            one[e, i] = True
            np.testing.assert_array_equal(scan_all(pos, heading, one, walls, n_walls, radius, present, B, R)[e, i],
                                          got[e, i])


# --------------------------------------------------------------------------------------------------
# batch invariance
# --------------------------------------------------------------------------------------------------


def test_batch_invariance_bit_for_bit():
    # big enough that the batched calls take the threaded paths and the single-env calls do not
    walls, n_walls, pos, heading, radius, present = random_scene(5, E=16, N=25, k_max=60)
    n_walls[0] = 60
    assert pos.shape[0] * pos.shape[1] * walls.shape[1] >= geo._PARALLEL_MIN_PAIRS
    assert pos.shape[1] * walls.shape[1] < geo._PARALLEL_MIN_PAIRS
    rng = np.random.default_rng(5)
    scanners = rng.random(present.shape) < 0.7
    disp = rng.normal(0, 1.0, pos.shape)
    B, R = 360, 9.0
    lid = scan_all(pos, heading, scanners, walls, n_walls, radius, present, B, R)
    dist, near = geo.segment_distance(pos, walls, n_walls)
    frac = geo.sweep_discs(pos, disp, radius, scanners, walls, n_walls)
    clr = geo.pairwise_clearance(pos, radius, present)
    for e in range(16):
        for k_keep in (walls.shape[1], max(1, int(n_walls[e]))):  # same padding, and trimmed
            s = slice(e, e + 1)
            w = walls[s, :k_keep]
            np.testing.assert_array_equal(
                scan_all(pos[s], heading[s], scanners[s], w, n_walls[s], radius[s], present[s], B, R), lid[s])
            d1, n1 = geo.segment_distance(pos[s], w, n_walls[s])
            np.testing.assert_array_equal(d1, dist[s])
            np.testing.assert_array_equal(n1, near[s])
            np.testing.assert_array_equal(geo.sweep_discs(pos[s], disp[s], radius[s], scanners[s], w, n_walls[s]),
                                          frac[s])
        np.testing.assert_array_equal(geo.pairwise_clearance(pos[s], radius[s], present[s]), clr[s])


# --------------------------------------------------------------------------------------------------
# sweep_discs
# --------------------------------------------------------------------------------------------------


def _clear_start(rng, w, n, extent=6.0, margin=0.0):
    pts, rads = [], []
    while len(pts) < n:
        p = rng.uniform(-extent, extent, 2)
        r = rng.uniform(0.1, 0.6)
        d, _ = geo.segment_distance(p[None, None], w[None], np.array([len(w)]))
        if d[0, 0] - r > margin:
            pts.append(p)
            rads.append(r)
    return np.array(pts)[None], np.array(rads)[None]


def test_sweep_never_ends_inside_a_wall():
    rng = np.random.default_rng(8)
    blocked = 0
    for s in range(6):
        w = random_walls(rng, 30, extent=4.0)
        oracle = StaticOracle(w)
        pos, rad = _clear_start(rng, w, 19, extent=4.0)
        movers = np.ones((1, 19), bool)
        nw = np.array([len(w)])
        for step in range(25):
            # big random moves and moves straight at the nearest wall
            disp = rng.normal(0, 1.5, pos.shape)
            _, near = geo.segment_distance(pos, w[None], nw)
            toward = rng.random(19) < 0.4
            disp[0, toward] = (near[0, toward] - pos[0, toward]) * rng.uniform(1.0, 3.0, (toward.sum(), 1))
            frac = geo.sweep_discs(pos, disp, rad, movers, w[None], nw)
            assert np.all((frac >= 0) & (frac <= 1))
            blocked += int((frac < 1).sum())
            new = pos + frac[..., None] * disp
            d, _ = geo.segment_distance(new, w[None], nw)
            assert np.all(d - rad >= 0.0), (d - rad).min()
            for i in range(19):
                if d[0, i] - rad[0, i] > 1e-9:
                    assert not oracle.collides(new[0, i], rad[0, i])
            pos = new
    assert blocked > 300


def test_sweep_does_not_tunnel_and_is_tight():
    rng = np.random.default_rng(9)
    skin = 1e-6
    n_tight = 0
    for s in range(10):
        w = random_walls(rng, 20, extent=4.0)
        nw = np.array([len(w)])
        pos, rad = _clear_start(rng, w, 40, extent=4.0, margin=2 * skin)
        disp = rng.normal(0, 3.0, pos.shape)
        frac = geo.sweep_discs(pos, disp, rad, np.ones((1, 40), bool), w[None], nw, skin=skin)
        ts = np.linspace(0.0, 1.0, 257)
        for i in range(40):
            path = pos[0, i] + (frac[0, i] * ts)[:, None] * disp[0, i]
            d, _ = geo.segment_distance(path[None], w[None], nw)
            assert np.all(d[0] - rad[0, i] >= skin * (1 - 1e-6)), "path passes through a wall"
            if frac[0, i] < 1.0:
                # stopped about skin short of contact: the end clearance is in (0, skin]
                end_clear = d[0, -1] - rad[0, i]
                assert end_clear <= skin * (1 + 1e-6)
                n_tight += 1
    assert n_tight > 50


def test_sweep_head_on_and_endpoint_contact():
    w = np.array([[[-5.0, 0.0, 5.0, 0.0]]])
    nw = np.array([1])
    one = np.ones((1, 1), bool)
    f = geo.sweep_discs(np.array([[[0.0, 2.0]]]), np.array([[[0.0, -3.0]]]), np.array([[0.5]]), one, w, nw)
    assert f[0, 0] == pytest.approx((2.0 - 0.5 - 1e-6) / 3.0, abs=1e-12)
    # approaching the segment's end (the capsule's round cap) along its line
    f = geo.sweep_discs(np.array([[[8.0, 0.0]]]), np.array([[[-4.0, 0.0]]]), np.array([[0.5]]), one, w, nw)
    assert f[0, 0] == pytest.approx((3.0 - 0.5 - 1e-6) / 4.0, abs=1e-12)
    # a thin wall across a long move: stopped before it
    f = geo.sweep_discs(np.array([[[0.0, -10.0]]]), np.array([[[0.0, 20.0]]]), np.array([[0.3]]), one, w, nw)
    assert f[0, 0] == pytest.approx((10.0 - 0.3 - 1e-6) / 20.0, abs=1e-12)


def test_sweep_touching_and_penetrating_discs_may_move_away():
    w = np.array([[[-5.0, 0.0, 5.0, 0.0], [5.0, 0.0, 5.0, 5.0]]])
    nw = np.array([2])
    one = np.ones((1, 1), bool)

    def sweep(p, v, r=0.5):
        return geo.sweep_discs(np.array([[p]], float), np.array([[v]], float), np.array([[r]]), one, w, nw)[0, 0]

    touching = (0.0, 0.5)  # exactly touching the floor
    assert sweep(touching, (0.0, 1.0)) == 1.0  # away
    assert sweep(touching, (1.0, 0.0)) == 1.0  # along (slides)
    assert sweep(touching, (1.0, 0.3)) == 1.0  # away and along
    assert sweep(touching, (0.0, -1.0)) == 0.0  # into it: blocked
    assert sweep(touching, (1.0, -0.01)) == 0.0
    penetrating = (0.0, 0.2)
    assert sweep(penetrating, (0.0, 1.0)) == 1.0
    assert sweep(penetrating, (-2.0, 0.0)) == 1.0
    assert sweep(penetrating, (0.0, -0.1)) == 0.0
    # penetrating the floor and moving away from it, into the other wall: stopped at that wall
    f = sweep((3.0, 0.2), (3.0, 1.0))
    assert 0.0 < f < 1.0
    end = np.array([3.0, 0.2]) + f * np.array([3.0, 1.0])
    assert end[0] == pytest.approx(4.5 - 1e-6, abs=1e-9)
    # inside the skin (clearance 4e-7) and pushed into the wall: closes half the gap, no more
    p = np.array([[[0.0, 0.5 + 4e-7]]])
    f = geo.sweep_discs(p, np.array([[[0.0, -1.0]]]), np.array([[0.5]]), one, w, nw)
    assert f[0, 0] == pytest.approx(2e-7, rel=1e-6)
    # inside the skin, sliding along with a tiny inward component: moves (almost) all the way
    f = geo.sweep_discs(p, np.array([[[1.0, -1e-8]]]), np.array([[0.5]]), one, w, nw)
    assert f[0, 0] == 1.0


def test_sweep_grazing_a_wall_end_within_rounding():
    # the start is r (to rounding) from the wall's end and the move sweeps across that end: the
    # capsule test must not let rounding put the start "inside" and skip the wall
    w = np.array([[[1.0, 1.0, 0.05, 0.0]]])
    f = geo.sweep_discs(np.zeros((1, 1, 2)), np.array([[[1.0, 0.0]]]), np.array([[0.05]]),
                        np.ones((1, 1), bool), w, np.array([1]))
    assert f[0, 0] == 0.0
    rng = np.random.default_rng(13)
    for _ in range(300):
        a, b = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        r = rng.uniform(0.05, 0.5)
        p = b + r * _unit(rng.uniform(-np.pi, np.pi))  # r from the end b (to rounding)
        v = rng.normal(0, 2, 2)
        ww = np.array([[[*a, *b]]])
        f = geo.sweep_discs(p[None, None], v[None, None], np.array([[r]]), np.ones((1, 1), bool), ww,
                            np.array([1]))[0, 0]
        path = p + (f * np.linspace(0, 1, 129))[:, None] * v
        d, _ = geo.segment_distance(path[None], ww, np.array([1]))
        d0 = d[0, 0]
        assert np.all(d[0] >= min(r, d0) - 1e-12)


def test_sweep_free_motion_and_non_movers():
    rng = np.random.default_rng(10)
    pos = rng.uniform(-1, 1, (2, 5, 2))
    disp = rng.normal(0, 1, (2, 5, 2))
    rad = np.full((2, 5), 0.3)
    movers = np.ones((2, 5), bool)
    empty = np.zeros((2, 3, 4))
    assert np.all(geo.sweep_discs(pos, disp, rad, movers, empty, np.array([0, 0])) == 1.0)
    far = np.array([[[100.0, -100.0, 100.0, 100.0]]] * 2)
    assert np.all(geo.sweep_discs(pos, disp, rad, movers, far, np.array([1, 1])) == 1.0)
    # parallel to a wall at a clearance > skin
    w = np.array([[[-50.0, 0.0, 50.0, 0.0]]])
    f = geo.sweep_discs(np.array([[[0.0, 0.3 + 1e-5]]]), np.array([[[20.0, 0.0]]]), np.array([[0.3]]),
                        np.ones((1, 1), bool), w, np.array([1]))
    assert f[0, 0] == 1.0
    # non-movers and zero moves
    wall_in_way = np.array([[[-5.0, 2.0, 5.0, 2.0]]] * 2)
    stuck = np.zeros((2, 5, 2))
    stuck[..., 1] = 1.5
    push = np.zeros((2, 5, 2))
    push[..., 1] = 5.0
    f = geo.sweep_discs(stuck, push, rad, np.zeros((2, 5), bool), wall_in_way, np.array([1, 1]))
    assert np.all(f == 1.0)
    f = geo.sweep_discs(stuck, np.zeros_like(push), rad, movers, wall_in_way, np.array([1, 1]))
    assert np.all(f == 1.0)
    f = geo.sweep_discs(stuck, push, rad, movers, wall_in_way, np.array([1, 1]))
    np.testing.assert_allclose(f, (2.0 - 1.5 - 0.3 - 1e-6) / 5.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    seg=st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    start=st.lists(st.floats(-4, 4), min_size=2, max_size=2),
    disp=st.lists(st.floats(-6, 6), min_size=2, max_size=2),
    r=st.floats(0.05, 1.0),
)
def test_sweep_single_segment_property(seg, start, disp, r):
    w = np.array([[seg]], float)
    nw = np.array([1])
    p = np.array([[start]], float)
    v = np.array([[disp]], float)
    rad = np.array([[r]])
    d0, _ = geo.segment_distance(p, w, nw)
    f = geo.sweep_discs(p, v, rad, np.ones((1, 1), bool), w, nw)[0, 0]
    assert 0.0 <= f <= 1.0
    d1, _ = geo.segment_distance(p + f * v, w, nw)
    if d0[0, 0] > r:
        assert d1[0, 0] - r >= 0.0
        path = p[0, 0] + (f * np.linspace(0, 1, 65))[:, None] * v[0, 0]
        dp, _ = geo.segment_distance(path[None], w, nw)
        assert np.all(dp >= r)
    else:
        assert d1[0, 0] >= d0[0, 0] - 1e-12 * (1 + d0[0, 0])


# --------------------------------------------------------------------------------------------------
# pairwise clearance, helpers, validation
# --------------------------------------------------------------------------------------------------


def test_pairwise_clearance():
    rng = np.random.default_rng(12)
    pos = rng.uniform(-3, 3, (3, 6, 2))
    rad = rng.uniform(0.1, 0.5, (3, 6))
    present = rng.random((3, 6)) < 0.7
    c = geo.pairwise_clearance(pos, rad, present)
    for e in range(3):
        for i in range(6):
            for j in range(6):
                if i == j or not (present[e, i] and present[e, j]):
                    assert c[e, i, j] == np.inf
                else:
                    want = np.hypot(*(pos[e, i] - pos[e, j])) - rad[e, i] - rad[e, j]
                    assert c[e, i, j] == pytest.approx(want, abs=1e-12)
    np.testing.assert_array_equal(c, c.transpose(0, 2, 1))


def test_fast_atan2_error_bound():
    ang = np.linspace(-np.pi, np.pi, 20001)
    for scale in (1e-300, 1e-8, 1.0, 1e8):
        for a in ang:
            y, x = scale * math.sin(a), scale * math.cos(a)
            err = abs(geo._fast_atan2(y, x) - math.atan2(y, x))
            err = min(err, abs(err - 2 * math.pi))
            assert err < geo._ATAN_TOL / 10
    for y, x in [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 0.0)]:
        assert abs(geo._fast_atan2(y, x) - math.atan2(y, x)) < 1e-5 or (y, x) == (0.0, -1.0)


def test_validation():
    pos = np.zeros((1, 2, 2))
    walls = np.zeros((1, 3, 4))
    with pytest.raises(ValueError):
        geo.segment_distance(np.zeros((1, 2, 3)), walls, np.array([1]))
    with pytest.raises(ValueError):
        geo.segment_distance(pos, walls, np.array([4]))
    with pytest.raises(TypeError):
        geo.segment_distance(pos, walls, np.array([1.0]))
    with pytest.raises(TypeError):
        geo.sweep_discs(pos, pos, np.ones((1, 2)), np.ones((1, 2)), walls, np.array([1]))
    with pytest.raises(ValueError):
        geo.lidar_scan(pos, np.zeros((1, 2)), np.ones((1, 2), bool), walls, np.array([1]), pos, np.ones((1, 2)),
                       np.ones((1, 2), bool), 0, 5.0)
    # float32 and integer coordinates are accepted (converted)
    d32, _ = geo.segment_distance(pos.astype(np.float32), walls.astype(np.float32), np.array([1], np.int32))
    assert d32.dtype == np.float64
