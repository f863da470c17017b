"""Benchmark rows: evaluation throughput and the wall time of the paper's sensitivity protocol.

Evaluated episodes per second for the published GA3C-CADRL (if its checkpoint is found; else for the
"straight" controller) on the paper's training ranges: each episode draws its config's variables
uniformly from the ranges' grid (a mix of easy and hard points, as the sensitivity protocol has),
ends at the goal, the first collision (training-style episodes, the sensitivity default) or the
150-step limit, and runs in batches of 128 environments on one process with one thread. The paper's
full protocol, 7 variables x 2 points x 5000 episodes = 70,000 episodes, is extrapolated from the
measured episodes, for one process and from a local pool of as many processes as this machine has
CPUs running the 14 ranking points (start-up and warm-up included). The hierarchical navigator's
rows drive the same episodes (to the time limit) straight at its waypoints and straight at the goal,
and time one global plan across a 9-room map (a replan of the static suite's longest path from a
fresh start: Dijkstra on the grid, string pulling, tightening).
"""

from __future__ import annotations

import os
import time

import numpy as np

from marl_evo.config import DESIGN_VARIABLES, paper_ranges
from marl_evo.planning.global_planner import map_from_walls, plan_path, polyline_length
from marl_evo.shared_files import find_ga3c
from marl_evo.world.scenario import cached_map

PAPER_EPISODES = 7 * 2 * 5000


def _policy_spec() -> tuple[str, str]:
    ga3c = find_ga3c()
    return (ga3c, "GA3C-CADRL") if ga3c else ("straight", "straight")


def training_range_configs(n: int, seed: int = 0):
    """n configs with every variable drawn from its training range's 5-point grid."""
    ranges = paper_ranges()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        values = {}
        for name in DESIGN_VARIABLES:
            grid = ranges[name].grid(5)
            values[name] = grid[int(rng.integers(len(grid)))]
        out.append(ranges.base.replace(**values))
    return out


def episodes_per_second(spec: str, episodes_per_config: int, configs: int, num_envs: int = 128,
                        end_on_collision: bool = True) -> tuple[float, int]:
    """(episodes/s, episodes measured) over ``configs`` configs drawn from the training ranges."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.plan import cached_policy
    from marl_evo.evaluation.rollout import limit_threads, run_seeds

    limit_threads(1)
    cfgs = training_range_configs(configs)
    policy = cached_policy(spec, cfgs[0])
    run_seeds(cfgs[0], policy, list(range(4)), num_envs=4, map_indices=[0, 1, 2, 3])  # warm-up
    total = 0
    t0 = time.perf_counter()
    for i, cfg in enumerate(cfgs):
        seeds = list(range(1000 * i, 1000 * i + episodes_per_config))
        maps = [k % 50 for k in range(episodes_per_config)]
        run_seeds(cfg, policy, seeds, map_indices=maps, num_envs=num_envs, end_on_collision=end_on_collision)
        total += episodes_per_config
    return total / (time.perf_counter() - t0), total


def pool_episodes_per_second(spec: str, episodes: int, workers: int) -> tuple[float, int]:
    """(episodes/s, episodes) of the paper's 14 ranking points (7 variables x 2 ends, others moderate)
    run by a local pool of ``workers`` processes (start-up and warm-up included)."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.plan import Protocol, run_plan
    from marl_evo.evaluation.sensitivity import sensitivity_points

    points, _ = sensitivity_points(spec, sweep=0)
    points = [p for p in points if p.key != "moderate"]
    protocol = Protocol(episodes=episodes, maps=max(1, episodes // 10), end_on_collision=True, chunk_episodes=256)
    t0 = time.perf_counter()
    run_plan(points[1:], protocol, workers=workers)
    return len(points) * episodes / (time.perf_counter() - t0), len(points) * episodes


def replan_seconds(plans: int) -> tuple[float, float]:
    """(median seconds per plan, plan length [m]): plans from ``plans`` start points near the 9-room
    cell's longest path's start to its goal (each start new, so none is remembered)."""
    config = paper_ranges().moderate().replace(room_number=9, pedestrian_number=0)
    clearance = config.robot_radius + 0.1
    world = map_from_walls(cached_map(config, 0).walls)
    start, goal, _ = world.longest_shortest_path(config.robot_radius + 0.2)
    rng = np.random.default_rng(0)
    starts = [start + rng.uniform(-0.3, 0.3, 2) for _ in range(plans)]
    starts = [s for s in starts if world.is_free(s[None], clearance)[0]] or [start]
    plan_path(world, starts[0], goal, clearance)  # warm-up (the grid graph is built once per map)
    times, length = [], 0.0
    for s in starts:
        t0 = time.perf_counter()
        path = plan_path(world, s, goal, clearance)
        times.append(time.perf_counter() - t0)
        length = polyline_length(path)
    return float(np.median(times)), length


def rows(quick: bool = False) -> list[tuple[str, float, str]]:
    spec, name = _policy_spec()
    per_config, configs = (128, 2) if quick else (256, 6)
    eps, measured = episodes_per_second(spec, per_config, configs)
    eps_time, _ = episodes_per_second(spec, per_config // 2, max(1, configs // 2), end_on_collision=False)
    cpus = os.cpu_count() or 1
    pool, pooled = pool_episodes_per_second(spec, 32 if quick else 256, cpus)
    # the hierarchical navigator's cost: the same episodes driven straight at the waypoint and at the goal
    nav_episodes, nav_configs = (16, 1) if quick else (64, 3)
    nav, _ = episodes_per_second("wp+straight", nav_episodes, nav_configs, num_envs=16, end_on_collision=False)
    plain, _ = episodes_per_second("straight", nav_episodes, nav_configs, num_envs=16, end_on_collision=False)
    guarded, _ = episodes_per_second("wp+guard+crowd+straight", nav_episodes, nav_configs, num_envs=16,
                                     end_on_collision=False)
    plan_s, plan_m = replan_seconds(3 if quick else 9)
    return [
        (f"{name} evaluation, training ranges, episodes end at first collision (1 process)", eps, "episodes/s"),
        (f"{name} evaluation, training ranges, episodes go on to the time limit (1 process)", eps_time, "episodes/s"),
        (f"{name} evaluation, the 14 ranking points, local pool of {cpus} processes (start-up included)", pool,
         "episodes/s"),
        (f"paper protocol 7 x 2 x 5000 episodes, 1 process (extrapolated from {measured} measured episodes)",
         PAPER_EPISODES / eps / 60, "min"),
        (f"paper protocol 7 x 2 x 5000 episodes, pool of {cpus} (extrapolated from {pooled} measured episodes)",
         PAPER_EPISODES / pool / 60, "min"),
        ("hierarchical navigator wp+straight (global plan + gap waypoints), training ranges, to the time limit, "
         "16 envs (1 process)", nav, "episodes/s"),
        ("straight alone on the same episodes", plain, "episodes/s"),
        ("navigator's cost: straight / wp+straight episodes/s", plain / nav, "x"),
        ("the same with the wall and crowd guards, wp+guard+crowd+straight, same episodes", guarded, "episodes/s"),
        ("the guards' cost: wp+straight / wp+guard+crowd+straight episodes/s", nav / guarded, "x"),
        (f"global plan across a 9-room map ({plan_m:.0f} m, from a new start: grid search, string pulling, "
         "tightening)", 1000.0 * plan_s, "ms"),
    ]
