"""The predictive planner: its predictions of scripted walkers, and that it drives within its limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.evaluation.rollout import run_seeds
from marl_evo.oracle import record_futures
from marl_evo.planning.predictive import PredictivePlanner, predict
from marl_evo.policies.registry import load
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.scenario import build_scenario


def test_a_steady_turn_is_predicted_on_its_circle():
    omega, speed, dt = 0.1, 1.0, 0.2
    angles = omega * np.arange(-1, 30)
    vel = speed * np.stack([np.cos(angles), np.sin(angles)], -1)
    pos = np.cumsum(vel * dt, axis=0)
    out = predict(pos[1][None], vel[1][None], vel[0][None], np.zeros((1, 2, 2)), np.zeros(1, np.int64), dt, 20)
    np.testing.assert_allclose(out[:, 0], pos[1:22], atol=1e-9)
    straight = predict(pos[1][None], vel[1][None], vel[0][None], np.zeros((1, 2, 2)), np.zeros(1, np.int64), dt, 20,
                       turn_rates=False)
    assert np.hypot(*(straight[-1, 0] - pos[21])) > 1.0  # constant velocity leaves the circle


def test_a_pacing_walker_is_predicted_to_turn_back_at_its_turning_points():
    a, b = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    pos, vel, prev = np.array([[1.0, 0.0]]), np.array([[-1.0, 0.0]]), np.array([[-1.0, 0.0]])
    turns = np.array([[b, a]])
    out = predict(pos, vel, prev, turns, np.array([2]), 0.2, 30)
    # 1 m to a, then 4 m back towards b: after 2 s (10 steps) it stands 1 m past a, at x = 1
    np.testing.assert_allclose(out[5, 0], [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(out[10, 0], [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(out[30, 0], [4.0 - 1.0, 0.0], atol=1e-9)


def test_its_memory_predicts_the_linear_walkers_of_a_real_episode():
    """After watching a crowd of linear walkers for 20 s, the remembered turning points predict where
    they are 3 s later better than constant velocity does."""
    config = paper_ranges().moderate().replace(room_number=0, pedestrian_policy=0.0, pedestrian_number=10,
                                               end_on_collision=False)
    scenario = build_scenario(config, 3)
    truth = record_futures([scenario])[0].positions
    ctrl = PredictivePlanner()
    sim = CrowdSimulation(config, 1, controllers={"p": ctrl}, robot_controller="static")
    sim.reset([3])
    ctrl.reset(sim.state, np.array([0]))
    for _ in range(100):
        sim.step()
        ctrl._observe(sim.state, 0, 0)
    m = ctrl._memory
    idx = np.arange(1, sim.state.present[0].sum())
    args = (sim.state.pos[0, idx], m["vel"][0, idx], m["prev"][0, idx], m["turns"][0, idx], m["n_turns"][0, idx], 0.2, 15)
    remembered = predict(*args)
    constant = predict(*args, turn_rates=False, turning_points=False)
    err = lambda p: np.hypot(*(p[15] - truth[115]).T).mean()  # noqa: E731
    assert (m["n_turns"][0, idx] == 2).sum() >= 5
    assert err(remembered) < 0.5 * err(constant)


def test_predictive_drives_within_the_robot_limits_and_reaches_goals():
    config = paper_ranges().easiest().replace(pedestrian_number=10)
    records = run_seeds(config, "predictive", list(range(8)))
    assert sum(r.success for r in records) >= 6
    wp = run_seeds(config, "wp+predictive", list(range(4)))
    assert sum(r.reached for r in wp) >= 3


def test_predictive_is_deterministic_and_bounded():
    config = paper_ranges().moderate().replace(end_on_collision=False)
    policy = load("predictive")
    outs = []
    for _ in range(2):
        ctrl = policy.as_controller()
        sim = CrowdSimulation(config, 2, controllers={"p": ctrl}, robot_controller="p")
        sim.reset([5, 6])
        acts = []
        for _ in range(15):
            mask = np.zeros(sim.state.pos.shape[:2], bool)
            mask[:, 0] = True
            a = ctrl.act(sim.state, mask, None)
            acts.append(a[:, 0].copy())
            sim.step()
        outs.append(np.array(acts))
    np.testing.assert_array_equal(outs[0], outs[1])
    assert (outs[0][..., 0] >= 0).all() and (outs[0][..., 0] <= config.robot_speed + 1e-12).all()
    assert (np.abs(outs[0][..., 1]) <= config.robot_max_turn + 1e-12).all()


def test_horizon_shorter_than_the_steering_is_an_error():
    with pytest.raises(ValueError, match="horizon"):
        PredictivePlanner(horizon=4, hold=8)


def test_the_oracle_with_the_robot_turn_limit_solves_most_certified_episodes():
    from marl_evo.oracle import episode_ceilings
    from marl_evo.oracle.ceiling import against_ceiling

    config = EnvConfig.from_toml("envs/paper_moderate.toml")
    seeds = list(range(12))
    read = against_ceiling([r.success for r in run_seeds(config, "oracle", seeds)], episode_ceilings(config, seeds))
    assert read["successes_ruled_out"] == 0 and read["of_ceiling"] >= 0.75
    assert math.isfinite(read["success"])


def test_reverse_steps_add_a_turned_back_disc_per_moving_agent_for_that_many_steps():
    planner = PredictivePlanner(reverse_steps=3)
    pos = np.array([[1.0, 0.0], [4.0, 4.0]])
    vel = np.array([[1.0, 0.0], [0.0, 0.0]])  # the second stands: no second disc
    others = predict(pos, vel, vel, np.zeros((2, 2, 2)), np.zeros(2, np.int64), 0.2, 20)
    more, radii = planner._with_reversals(others, np.array([0.3, 0.4]), vel, 0.2)
    assert more.shape == (21, 3, 2) and radii.tolist() == [0.3, 0.4, 0.3]
    np.testing.assert_allclose(more[:4, 2], [[1.0 - 0.2 * k, 0.0] for k in range(4)])
    assert (more[4:, 2] > 1e5).all()  # then no disc
    np.testing.assert_array_equal(more[:, :2], others)
    with pytest.raises(ValueError, match="reverse_steps"):
        PredictivePlanner(reverse_steps=30)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_where_a_walker_started_is_remembered_as_its_turning_point(seed):
    """With ``start_turns`` every agent seen at the episode's first step has its start as a turning
    point; a linear walker that turned back at its far end is then known to pace between the two, so
    its next 3 s are predicted at least twice as close as without (straight on past its start)."""
    config = paper_ranges().moderate().replace(room_number=0, pedestrian_policy=0.0, pedestrian_number=10,
                                               end_on_collision=False)
    scenario = build_scenario(config, seed)
    truth = record_futures([scenario])[0].positions
    planners = {k: PredictivePlanner(start_turns=k) for k in (False, True)}
    sims = {}
    for k, planner in planners.items():
        sims[k] = CrowdSimulation(config, 1, controllers={"p": planner}, robot_controller="static")
        sims[k].reset([seed])
        planner.reset(sims[k].state, np.array([0]))
        planner._observe(sims[k].state, 0, 0)
    starts = sims[True].state.pos[0].copy()
    idx = np.arange(1, sims[True].state.present[0].sum())
    m = planners[True]._memory
    np.testing.assert_array_equal(m["turns"][0, idx, 0], starts[idx])
    assert (m["n_turns"][0, idx] == 1).all()
    assert (planners[False]._memory["n_turns"][0] == 0).all()
    errors = {False: [], True: []}
    for step in range(1, 120):
        for k, planner in planners.items():
            sims[k].step()
            planner._observe(sims[k].state, 0, 0)
        mt, mf = planners[True]._memory, planners[False]._memory
        once = idx[mf["n_turns"][0, idx] == 1]  # seen to turn back once: at the far end of its walk
        if len(once) == 0:
            continue
        assert (mt["n_turns"][0, once] == 2).all()
        np.testing.assert_allclose(mt["turns"][0, once, 1], starts[once])
        if step + 15 >= len(truth):
            continue
        for k, mem in ((True, mt), (False, mf)):
            out = predict(sims[k].state.pos[0, once], mem["vel"][0, once], mem["prev"][0, once],
                          mem["turns"][0, once], mem["n_turns"][0, once], 0.2, 15)
            gap = out[15] - truth[step + 15, once - 1]  # truth: the walkers only
            errors[k].append(np.hypot(gap[:, 0], gap[:, 1]).mean())
    assert len(errors[True]) >= 10
    assert np.mean(errors[True]) < 0.5 * np.mean(errors[False])


def test_each_agents_prediction_is_the_same_alone_or_among_others():
    """`predict` handles every agent at once; an agent's prediction does not depend on the others."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        p = int(rng.integers(1, 12))
        pos = rng.uniform(-5, 5, (p, 2))
        vel = rng.uniform(-2, 2, (p, 2)) * (rng.random((p, 1)) < 0.8)
        prev = np.where(rng.random((p, 1)) < 0.5, vel, vel + rng.normal(0, 0.1, (p, 2)))
        n = rng.integers(0, 3, p)
        turns = pos[:, None, :] + vel[:, None, :] * rng.uniform(-3, 3, (p, 2, 1))
        together = predict(pos, vel, prev, turns, n, 0.2, 20)
        for j in range(p):
            one = slice(j, j + 1)
            alone = predict(pos[one], vel[one], prev[one], turns[one], n[one], 0.2, 20)
            np.testing.assert_array_equal(together[:, j : j + 1], alone)
