"""Timings of the geometry kernels (lidar, wall distance) on a synthetic cluttered scene.

Scene (per environment): a 20 m x 20 m arena (4 walls), two partition walls with doorways (4
segments) and 48 square posts of side 0.4-1.2 m (192 segments): 200 wall segments; 20 agents
(radius 0.2-0.5 m) placed clear of the walls and of each other. Lidar: 360 beams, range 10 m.

``rows(quick)`` returns (name, value, unit) rows; every figure is the median of repeated timed
calls after a warm-up call (which also pays the JIT compilation or cache load).
"""

from __future__ import annotations

import time

import numba
import numpy as np

from marl_evo.world import geometry as geo

N_BEAMS = 360
MAX_RANGE = 10.0
N_AGENTS = 20


def make_scene(n_envs: int, n_agents: int = N_AGENTS, seed: int = 0):
    """Random cluttered scenes: (walls [E, 200, 4], n_walls [E], pos [E, N, 2], heading [E, N],
    radius [E, N])."""
    rng = np.random.default_rng(seed)
    walls_all, pos_all, rad_all = [], [], []
    for _ in range(n_envs):
        segs = [(-10, -10, 10, -10), (10, -10, 10, 10), (10, 10, -10, 10), (-10, 10, -10, -10),
                (-10, 0, -2, 0), (0, 0, 10, 0), (0, -10, 0, -5), (0, -3, 0, 10)]
        boxes = []
        while len(boxes) < 48:
            c = rng.uniform(-9, 9, 2)
            h = rng.uniform(0.2, 0.6)
            if any(np.abs(c - b[0]).max() < h + b[1] + 0.3 for b in boxes):
                continue
            boxes.append((c, h))
            x0, y0, x1, y1 = c[0] - h, c[1] - h, c[0] + h, c[1] + h
            segs += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
        w = np.array(segs, dtype=np.float64)
        pts, rads = [], []
        while len(pts) < n_agents:
            p = rng.uniform(-9.5, 9.5, 2)
            r = rng.uniform(0.2, 0.5)
            d, _ = geo.segment_distance(p[None, None], w[None], np.array([len(w)]))
            inside = any(np.abs(p - b[0]).max() < b[1] for b in boxes)
            if inside or d[0, 0] < r + 0.05:
                continue
            if any(np.hypot(*(p - q)) < r + rq + 0.05 for q, rq in zip(pts, rads)):
                continue
            pts.append(p)
            rads.append(r)
        walls_all.append(w)
        pos_all.append(pts)
        rad_all.append(rads)
    walls = np.stack(walls_all)
    n_walls = np.full(n_envs, walls.shape[1], dtype=np.int64)
    pos = np.array(pos_all, dtype=np.float64)
    heading = rng.uniform(-np.pi, np.pi, (n_envs, n_agents))
    radius = np.array(rad_all, dtype=np.float64)
    return walls, n_walls, pos, heading, radius


def _median_us(fn, repeats: int, inner: int = 1) -> float:
    fn()  # warm-up (JIT / cache load)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return float(np.median(times) * 1e6)


def rows(quick: bool = False) -> list[tuple[str, float, str]]:
    reps = 5 if quick else 21
    out: list[tuple[str, float, str]] = []

    walls, n_walls, pos, heading, radius = make_scene(64)
    E, N = pos.shape[:2]
    present = np.ones((E, N), dtype=bool)
    robot = np.zeros((E, N), dtype=bool)
    robot[:, 0] = True

    def scan(e_slice, scanners):
        return lambda: geo.lidar_scan(pos[e_slice], heading[e_slice], scanners, walls[e_slice],
                                      n_walls[e_slice], pos[e_slice], radius[e_slice],
                                      present[e_slice], N_BEAMS, MAX_RANGE)

    one = slice(0, 1)
    t = _median_us(scan(one, robot[one]), reps, inner=20)
    out.append(("lidar, 1 env x 1 scanner (360 beams, 200 segs, 19 discs)", t, "us/scan"))
    t = _median_us(scan(slice(None), robot), reps, inner=5)
    out.append(("lidar, 64 envs x 1 scanner", t / E, "us/scan"))
    all19 = np.zeros((E, N), dtype=bool)
    all19[:, :19] = True
    t = _median_us(scan(slice(None), all19), reps)
    out.append(("lidar, 64 envs x 19 scanners", t / E, "us/env"))
    out.append(("lidar, 64 envs x 19 scanners", t / (E * 19), "us/scan"))
    t = _median_us(lambda: geo.lidar_scan_reference(pos[one], heading[one], robot[one], walls[one],
                                                    n_walls[one], pos[one], radius[one], present[one],
                                                    N_BEAMS, MAX_RANGE, dtype=np.float32),
                   max(3, reps // 2))
    out.append(("lidar brute force numpy float32, 1 scan", t, "us/scan"))
    pts = np.ascontiguousarray(pos[:, :19])
    rad19 = np.ascontiguousarray(radius[:, :19])
    disp = np.random.default_rng(1).normal(0.0, 0.2, pts.shape)
    movers = np.ones((E, 19), dtype=bool)

    def seg():
        return geo.segment_distance(pts, walls, n_walls)

    def sweep():
        return geo.sweep_discs(pts, disp, rad19, movers, walls, n_walls)

    t = _median_us(seg, reps, inner=5)
    out.append(("segment_distance, 64 envs x 19 points x 200 segs", t, "us/call"))
    t = _median_us(sweep, reps, inner=5)
    out.append(("sweep_discs, 64 envs x 19 discs x 200 segs", t, "us/call"))

    # the same batched calls on one thread (the parallel figures suffer most from a busy machine)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        t = _median_us(scan(slice(None), robot), reps, inner=2)
        out.append(("lidar, 64 envs x 1 scanner, 1 thread", t / E, "us/scan"))
        t = _median_us(seg, reps, inner=2)
        out.append(("segment_distance, 64 envs x 19 points, 1 thread", t, "us/call"))
        t = _median_us(sweep, reps, inner=2)
        out.append(("sweep_discs, 64 envs x 19 discs, 1 thread", t, "us/call"))
    finally:
        numba.set_num_threads(threads)
    return out


if __name__ == "__main__":
    for name, value, unit in rows():
        print(f"{name:60s} {value:12.1f} {unit}")
