"""The solvability oracle: hand-made cases with known answers, both bounds against the simulator, and
the walkers' recorded future against real rollouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.evaluation.rollout import run_seeds
from marl_evo.oracle import (
    CAUSES,
    PedestrianFuture,
    Problem,
    ReactivePedestrians,
    episode_ceilings,
    record_futures,
    search,
    solve_problem,
    summarize_ceilings,
)
from marl_evo.oracle.ceiling import against_ceiling
from marl_evo.world.scenario import build_scenario


def _box(x0, y0, x1, y1) -> np.ndarray:
    return np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], float)


def _problem(start, goal, walls=None, peds=None, radii=None, steps=150, bounds=None) -> Problem:
    if peds is None:
        peds = np.zeros((steps + 1, 0, 2))
        radii = np.zeros(0)
    return Problem(start=np.array(start, float), goal=np.array(goal, float), radius=0.5, speed=1.0, dt=0.2,
                   tolerance=0.3, max_steps=steps, walls=np.zeros((0, 4)) if walls is None else walls,
                   bounds=bounds, future=PedestrianFuture(np.asarray(peds, float), np.asarray(radii, float)))


def test_open_arena_is_solvable_at_the_speed_limit():
    p = _problem([0, 0], [8, 0])
    c = solve_problem(p)
    assert c.solvable is True and c.walls_only is True and c.cause is None
    # 7.7 m to the tolerance disc at 0.2 m per step: 39 steps at the earliest; the certified grid path
    # may need one step more (it stands on cell centres)
    assert c.arrival_bound <= 39 <= c.arrival <= 40


def test_goal_farther_than_the_time_limit_allows_is_route_too_long():
    c = solve_problem(_problem([0, 0], [40, 0]))
    assert c.solvable is False and c.walls_only is False and c.cause == CAUSES[0]


def test_corridor_closed_by_standing_pedestrians_is_unsolvable():
    walls = _box(-1, -1, 12, 1)  # a 2 m wide corridor; two standing discs of 0.5 m close it at x = 5
    peds = np.broadcast_to(np.array([[5.0, -0.5], [5.0, 0.5]]), (151, 2, 2))
    p = _problem([0, 0], [10, 0], walls=walls, peds=peds, radii=[0.5, 0.5], bounds=(-1.5, -1.5, 12.5, 1.5))
    c = solve_problem(p)
    assert c.solvable is False and c.walls_only is True and c.cause == CAUSES[2]
    open_corridor = _problem([0, 0], [10, 0], walls=walls, bounds=(-1.5, -1.5, 12.5, 1.5))
    assert solve_problem(open_corridor).solvable is True


def test_start_boxed_in_by_converging_walkers():
    n, steps = 12, 150
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], -1)
    radius = np.concatenate([np.linspace(2.5, 0.8, 6), np.full(steps + 1 - 6, 0.8)])  # closes in 5 steps
    peds = radius[:, None, None] * ring[None]
    c = solve_problem(_problem([0, 0], [8, 0], peds=peds, radii=np.full(n, 0.5)))
    assert c.solvable is False and c.cause == CAUSES[1]


def test_social_force_pedestrians_are_refused_by_name():
    scenario = build_scenario(EnvConfig(pedestrian_number=3), 0, pedestrian_controller="social_force")
    with pytest.raises(ReactivePedestrians, match="'social_force'"):
        record_futures([scenario])


def test_recorded_future_is_what_every_rollout_sees():
    config = paper_ranges().moderate().replace(end_on_collision=False)
    seeds = [3, 4, 5]
    futures = record_futures([build_scenario(config, s) for s in seeds])
    for robot in ("straight", "mpc"):
        for rec, fut in zip(run_seeds(config, robot, seeds, record_trajectories=True), futures):
            seen = rec.trajectory.positions[:, 1:]
            np.testing.assert_array_equal(seen, fut.positions[: len(seen)])


def _drawn_configs(n: int, seed: int) -> list[EnvConfig]:
    rng = np.random.default_rng(seed)
    return [paper_ranges().sample(rng) for _ in range(n)]


def test_oracle_succeeds_on_exactly_the_certified_episodes():
    """Every certified path, driven in the simulator by the holonomic robot, reaches the goal without a
    collision at its certified arrival step; no other episode succeeds."""
    seeds = list(range(100, 108))
    for config in _drawn_configs(3, 7):
        config = config.replace(robot_max_turn=math.pi)
        ceilings = episode_ceilings(config, seeds)
        records = run_seeds(config, "oracle", seeds)
        for c, r in zip(ceilings, records):
            assert r.success == (c.solvable is True), (config, c, r)
            if r.success:
                assert r.steps == c.arrival


def test_no_success_falls_on_an_episode_proven_unsolvable():
    seeds = list(range(30))
    ruled_out = successes = 0
    for rooms in (0, 2):
        config = paper_ranges().hardest().replace(room_number=rooms)
        ceilings = episode_ceilings(config, seeds)
        ruled_out += sum(c.solvable is False for c in ceilings)
        for policy in ("straight", "mpc"):
            flags = [r.success for r in run_seeds(config, policy, seeds)]
            successes += sum(flags)
            read = against_ceiling(flags, ceilings)
            assert read["successes_ruled_out"] == 0
            assert read["success"] <= read["ceiling_proven"]
    assert ruled_out > 0 and successes > 0  # the check had something to check


def test_no_grid_certifies_what_another_grid_rules_out():
    config = paper_ranges().hardest().replace(room_number=2)
    answers = [episode_ceilings(config, range(20), resolution=h, refine=0) for h in (0.1, 0.05)]
    for coarse, fine in zip(*answers):
        assert {coarse.solvable, fine.solvable} != {True, False}, (coarse, fine)


def test_certified_bound_is_below_the_proven_one_and_refining_decides_more():
    config = paper_ranges().moderate()
    coarse = episode_ceilings(config, range(12), resolution=0.1, refine=0)
    fine = episode_ceilings(config, range(12), resolution=0.1, refine=1)
    for a, b in zip(coarse, fine):
        if a.solvable is not None:
            assert b.solvable == a.solvable
        if a.arrival is not None and a.arrival_bound is not None:
            assert a.arrival_bound <= a.arrival
    s = summarize_ceilings(fine)
    assert s["certified"]["rate"] <= s["proven"]["rate"]
    assert s["undecided"] <= sum(c.solvable is None for c in coarse)


def test_the_certified_search_keeps_its_margins():
    """A certified path keeps the wall margin at every point, the pedestrians' clearance at every step."""
    config = paper_ranges().moderate().replace(end_on_collision=False)
    from marl_evo.oracle.ceiling import scenario_problem

    scenario = build_scenario(config, 11)
    problem = scenario_problem(scenario, record_futures([scenario])[0])
    bound = search(problem, 0.05, certified=True, keep_path=True)
    assert bound.arrival is not None and len(bound.path) == bound.arrival + 1
    steps = np.diff(bound.path, axis=0)
    assert np.all(np.hypot(steps[:, 0], steps[:, 1]) <= problem.step_len + 1e-12)
    fut = problem.future
    gaps = np.hypot(*(bound.path[:, None] - fut.positions[: len(bound.path)]).transpose(2, 0, 1))
    assert np.all(gaps[1:] >= problem.radius + fut.radius + 1e-6)
    assert np.hypot(*(bound.path[-1] - problem.goal)) <= problem.tolerance


def test_identical_episodes_are_solved_once_with_the_same_answer():
    """A static cell's runs differ only by seed: one solve serves them all, each answer under its own seed,
    and equal to solving each alone; episodes with walkers stay apart."""
    from marl_evo.oracle.ceiling import problem_digest, scenario_ceilings, scenario_problem

    still = EnvConfig(room_number=2, pedestrian_number=0, lidar_beams=8, time_limit=20.0)
    scenario = build_scenario(still, 3, map_pool=1)
    same = [scenario.__class__(**{**vars(scenario), "seed": s}) for s in (3, 4, 5)]
    crowd = [build_scenario(still.replace(pedestrian_number=6), s, map_pool=1) for s in (3, 4)]
    got = scenario_ceilings(same + crowd)
    assert [c.seed for c in got] == [3, 4, 5, 3, 4]
    alone = [solve_problem(scenario_problem(s, f), s.seed)
             for s, f in zip(same + crowd, record_futures(same + crowd))]
    assert [c.to_dict() for c in got] == [c.to_dict() for c in alone]
    futures = record_futures(crowd)
    digests = {problem_digest(scenario_problem(s, f))
               for s, f in zip(crowd, futures)}
    assert len(digests) == 2
