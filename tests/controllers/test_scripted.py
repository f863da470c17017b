"""Each scripted controller moves as defined, over many seeds."""

import numpy as np
import pytest

from marl_evo import CrowdSimulation, EnvConfig
from marl_evo.controllers import controller_names, make_controller
from marl_evo.simulation import SCRIPTED_WALKERS


def _run(policy_fraction, steps=200, envs=8, speed=1.5, rooms=2):
    cfg = EnvConfig(room_number=rooms, pedestrian_number=12, pedestrian_policy=policy_fraction,
                    pedestrian_speed=speed, lidar_beams=8, time_limit=200.0, end_on_collision=False)
    sim = CrowdSimulation(cfg, envs)
    sim.reset(list(range(envs)))
    names = np.array([sim.controller_names[e] for e in range(envs)])
    trace = [sim.state.pos.copy()]
    for _ in range(steps):
        sim.step()
        trace.append(sim.state.pos.copy())
    return sim, names, np.array(trace)  # [T+1, E, N, 2]


def test_linear_walkers_go_back_and_forth_at_constant_speed():
    sim, names, trace = _run(0.0, speed=1.5)
    s = sim.state
    e_idx, n_idx = np.nonzero(names == "linear")
    assert len(e_idx) > 50
    for e, i in zip(e_idx, n_idx):
        a, b = s.wp[e, i, 1], s.wp[e, i, 0]  # start, far end
        path = trace[:, e, i]
        ab = b - a
        length = np.linalg.norm(ab)
        if length < 1e-9:
            continue
        t = (path - a) @ ab / length**2
        off = np.abs((path - a) @ np.array([-ab[1], ab[0]]) / length)
        assert off.max() < 1e-9, "left its segment"
        assert t.min() > -1e-9 and t.max() < 1 + 1e-9
        step = np.linalg.norm(np.diff(path, axis=0), axis=1)
        # every step moves speed * dt, except those that reach an end and turn around within the step
        to_end = np.minimum(t, 1 - t)[:-1] * length
        turning = to_end < 1.5 * 0.2 + 1e-9
        assert length < 1.0 or (~turning).any()
        assert np.allclose(step[~turning], 1.5 * 0.2, atol=1e-9)
        if length > 0.6:
            assert (np.diff(np.sign(np.diff(t))) != 0).sum() >= 2, "did not go back and forth"


def test_circle_walkers_stay_on_their_circle():
    sim, names, trace = _run(0.8)
    s = sim.state
    e_idx, n_idx = np.nonzero((names == "circle") & (s.circle_radius > 0))
    assert len(e_idx) > 10
    for e, i in zip(e_idx, n_idx):
        r = np.linalg.norm(trace[:, e, i] - s.circle_center[e, i], axis=1)
        assert np.allclose(r, s.circle_radius[e, i], atol=1e-9)
        step = np.linalg.norm(np.diff(trace[:, e, i], axis=0), axis=1)
        assert np.allclose(step, step[0], atol=1e-9), "circle speed not constant"


def test_random_walkers_keep_mean_speed_near_the_setting():
    for speed in (1.0, 2.0):
        sim, names, trace = _run(0.8, steps=300, speed=speed)
        mask = names == "random_walk"
        step = np.linalg.norm(np.diff(trace, axis=0), axis=-1) / 0.2  # [T, E, N]
        mean = step[:, mask].mean()
        assert mean == pytest.approx(speed, rel=0.15)
        # speeds are redrawn: they vary over time
        assert step[:, mask].std() > 0.05 * speed


def test_policy_fraction_sets_the_share_of_hard_walkers():
    for fraction in (0.0, 0.4, 0.8):
        sim = CrowdSimulation(EnvConfig(pedestrian_number=10, pedestrian_policy=fraction, lidar_beams=8), 4)
        sim.reset(list(range(4)))
        for e in range(4):
            hard = sum(n in ("circle", "random_walk") for n in sim.controller_names[e][1:])
            assert hard == round(fraction * 10)


def test_static_walkers_do_not_move():
    cfg = EnvConfig(pedestrian_number=5, lidar_beams=8)
    sim = CrowdSimulation(cfg, 2, pedestrian_controller="static")
    sim.reset([0, 1])
    before = sim.state.pos.copy()
    for _ in range(10):
        sim.step()
    assert np.array_equal(before[:, 1:], sim.state.pos[:, 1:])


@pytest.mark.parametrize("name", sorted(set(controller_names()) - {"policy"}))
def test_every_registered_controller_can_drive_the_robot(name):
    cfg = EnvConfig(room_number=1, pedestrian_number=3, lidar_beams=8, end_on_collision=False)
    sim = CrowdSimulation(cfg, 2, robot_controller=name)
    sim.reset([0, 1])
    for _ in range(20):
        sim.step()
        assert (sim.state.static_clearance[:, 0] >= 0).all()
        assert np.isfinite(sim.state.pos).all()
    assert make_controller(name).name == name


def test_scripted_set_is_registered():
    assert SCRIPTED_WALKERS <= set(controller_names())
