"""Pedestrians that step out of walls (`EnvConfig.hidden_pedestrians`, `marl_evo.world.stepping_out`)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from marl_evo import EnvConfig, paper_ranges
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.placement import PATH_MARGIN
from marl_evo.world.scenario import build_scenario
from marl_evo.world.stepping_out import ROUTE_GAP, _route

ROOMS = EnvConfig(room_number=4, convexity=1.0, pedestrian_number=8, pedestrian_policy=0.0, pedestrian_speed=1.0,
                  goal_distance_min=8.0, goal_distance_max=14.0)
HIDDEN = ROOMS.replace(hidden_pedestrians=3)


def _digest(scenario) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(scenario.map.walls, np.float64).tobytes())
    for a in scenario.agents:
        h.update(a.controller.encode())
        p = a.plan
        for v in (a.position, a.goal, [a.heading, a.radius, a.v_max, a.max_turn], p.waypoints,
                  [p.speed, *p.speed_range, p.period, *p.circle_center, p.circle_radius, p.circle_omega, p.circle_phase]):
            h.update(np.ascontiguousarray(v, np.float64).tobytes())
    h.update(np.uint64(scenario.key).tobytes())
    return h.hexdigest()[:16]


# digests of scenarios drawn by the code before hidden walkers existed (seeds 0, 1, 2)
BEFORE = [
    (EnvConfig(), None, ["aa3d366ab9ca86db", "1431fd94d929d6d3", "5177248aa1114ee4"]),
    (paper_ranges().hardest(), None, ["ead49667ee69c852", "4e573cac5db34b5b", "94a1c403f701ffe8"]),
    (paper_ranges().moderate(), "static", ["376e8218d805814b", "8bd3e0fded4a02d3", "c05b3fd69c775b63"]),
    (EnvConfig(map_family="campus", room_number=0), None, ["98571e1510c36b39", "14ee1fd8ea69452e", "723c0d6042bead53"]),
]


@pytest.mark.parametrize("config, override, digests", BEFORE)
def test_the_default_leaves_scenarios_byte_identical(config, override, digests):
    assert config.hidden_pedestrians == 0
    assert [_digest(build_scenario(config, s, pedestrian_controller=override)) for s in range(3)] == digests


def _hidden(scenario):
    return [i for i, a in enumerate(scenario.agents) if a.controller == "random_walk" and a.plan.speed == 0.0]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_hidden_walkers_start_against_a_wall_beside_the_route(seed):
    plain, hidden = build_scenario(ROOMS, seed), build_scenario(HIDDEN, seed)
    which = _hidden(hidden)
    assert len(which) == 3 and which == [6, 7, 8]  # the last three walkers
    for i in range(6):  # everything else is as it was
        assert np.array_equal(plain.agents[i].position, hidden.agents[i].position)
        assert np.array_equal(plain.agents[i].plan.waypoints, hidden.agents[i].plan.waypoints)
    robot = hidden.agents[0]
    points, _ = _route(hidden.map, tuple(robot.position.tolist()), tuple(robot.goal.tolist()), ROOMS.robot_radius)
    for i in which:
        a = hidden.agents[i]
        surface = hidden.map.distance_to_walls(a.position[None])[0] - a.radius
        assert PATH_MARGIN - 1e-9 <= surface <= 0.3  # touching a wall face
        to_route = np.linalg.norm(points - a.position, axis=1).min()
        assert a.radius + ROOMS.robot_radius + ROUTE_GAP - 1e-9 <= to_route <= 3.0 + 0.1  # beside, not on, the route
        others = [b for j, b in enumerate(hidden.agents) if j != i]
        gaps = [np.hypot(*(a.position - b.position)) - a.radius - b.radius for b in others]
        assert min(gaps) >= ROOMS.start_clearance
        # the walk goes across the route (its segment passes within a grid cell of it) and ends off it
        (end,) = a.plan.waypoints
        assert np.linalg.norm(points - end, axis=1).min() >= a.radius + ROOMS.robot_radius + ROUTE_GAP - 1e-9
        stops = [b.position for b in others] + [hidden.agents[j].plan.waypoints[0] for j in which if j != i]
        radii = [b.radius for b in others] + [hidden.agents[j].radius for j in which if j != i]
        assert min(np.hypot(*(end - p)) - a.radius - r for p, r in zip(stops, radii)) >= ROOMS.start_clearance
        t = np.linspace(0.0, 1.0, 200)[:, None]
        walk = a.position + t * (end - a.position)
        assert np.min(np.linalg.norm(walk[:, None] - points[None], axis=-1)) <= 0.1


def test_hidden_walkers_wait_until_their_release_then_cross_once():
    scenario = build_scenario(HIDDEN, 1)
    sim = CrowdSimulation(HIDDEN, 1, robot_controller="static")
    sim.reset([1], None, scenarios=[scenario])
    which = _hidden(scenario)
    release = np.array([scenario.agents[i].plan.period for i in which])
    ends = np.array([scenario.agents[i].plan.waypoints[0] for i in which])
    trail = [sim.state.pos[0, which].copy()]
    for _ in range(int(release.max() / HIDDEN.dt) + 60):
        sim.step()
        trail.append(sim.state.pos[0, which].copy())
    trail = np.array(trail)  # [steps + 1, k, 2]
    step = np.linalg.norm(np.diff(trail, axis=0), axis=-1)  # [steps, k]
    first = np.argmax(step > 1e-9, axis=0)  # the first step that moves
    # each stands still until its release time, then walks at the config's speed ...
    assert np.all((first + 1) * HIDDEN.dt >= release - 1e-9) and np.all(first * HIDDEN.dt <= release + 1e-9)
    assert np.allclose(step[first + 1, np.arange(len(which))], HIDDEN.pedestrian_speed * HIDDEN.dt, atol=1e-6)
    # ... across the route to its end, where it stays
    assert np.allclose(trail[-1], ends, atol=1e-6)


def test_hidden_walkers_need_scripted_walkers_and_leave_overrides_alone():
    static = build_scenario(HIDDEN, 0, pedestrian_controller="static")
    assert all(a.controller == "static" for a in static.agents[1:])


@pytest.mark.parametrize("value", [-1, 1.5, 9, True])
def test_bad_hidden_pedestrian_counts_are_refused(value):
    with pytest.raises(ValueError, match="hidden_pedestrians"):
        ROOMS.replace(hidden_pedestrians=value)


def test_unknown_keys_are_refused():
    with pytest.raises(ValueError, match="hidden_pedestrian"):
        EnvConfig.from_dict({"hidden_pedestrian": 2})
