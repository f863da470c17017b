"""Benchmark rows: the solvability oracle on episodes drawn over the paper's training ranges.

"ceiling of one episode" times recording the pedestrians' future with the batched core and solving both
bounds at 0.05 m (with the refinement where they differ, the walls-only answer and the cause), per
episode, on one thread; the episodes' scenarios are drawn before timing. The mean is over a fixed set
of episodes (one per drawn config), so it includes the rare refined ones. "predictive planner, one
step" times the planner's own work per step (memory, prediction, field, steering).
"""

from __future__ import annotations

import time

import numpy as np

from marl_evo.config import paper_ranges
from marl_evo.oracle.ceiling import scenario_problem, solve_problem
from marl_evo.oracle.future import record_futures
from marl_evo.planning.predictive import PredictivePlanner
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.scenario import build_scenario


def _episodes(n: int):
    rng = np.random.default_rng(2026)
    ranges = paper_ranges()
    return [build_scenario(ranges.sample(rng).replace(end_on_collision=False), 1000 + k) for k in range(n)]


def rows(quick: bool = False):
    scenarios = _episodes(8 if quick else 40)
    warm = scenarios[0]
    solve_problem(scenario_problem(warm, record_futures([warm])[0]))  # compile
    t0 = time.perf_counter()
    futures = record_futures(scenarios)
    t1 = time.perf_counter()
    certified = 0
    for scenario, future in zip(scenarios, futures):
        certified += solve_problem(scenario_problem(scenario, future)).solvable is True
    t2 = time.perf_counter()
    n = len(scenarios)
    return [
        ("ceiling of one episode (training ranges, 0.05 m, both bounds)", (t2 - t0) / n, "s/episode"),
        ("  of which recording the future (batched core)", (t1 - t0) / n, "s/episode"),
        ("predictive planner, one step (moderate config, 14 walkers)", 1000 * predictive_step(quick), "ms"),
    ]


def predictive_step(quick: bool) -> float:
    """Seconds per step of the predictive planner driving the robot (one environment; the simulator's
    own step is timed apart and left out)."""
    config = paper_ranges().moderate().replace(end_on_collision=False)
    planner = PredictivePlanner()
    sim = CrowdSimulation(config, 1)  # the robot's actions come from the planner, called here
    total, steps = 0.0, 0
    for seed in range(2 if quick else 6):
        sim.reset([seed])
        planner.reset(sim.state, np.array([0]))
        mask = np.zeros(sim.state.pos.shape[:2], bool)
        mask[0, 0] = True
        while True:
            t0 = time.perf_counter()
            actions = planner.act(sim.state, mask, None)
            if seed > 0:  # the first episode compiles and warms up
                total += time.perf_counter() - t0
                steps += 1
            if sim.step(actions).done[0, 0]:
                break
    return total / max(steps, 1)
