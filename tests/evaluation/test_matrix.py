"""The policy matrix and the classical controllers it compares."""

from __future__ import annotations

import json

import numpy as np
import pytest
from evaluation_helpers import TINY

from marl_evo.controllers import controller_names
from marl_evo.controllers.classical import navigation_field
from marl_evo.evaluation.matrix import MatrixResult, label, run_matrix, to_markdown, write_report
from marl_evo.evaluation.plan import Protocol
from marl_evo.evaluation.rollout import run_seeds, summarize
from marl_evo.policies.registry import load

OPEN = TINY.replace(arena_size=10.0, pedestrian_number=10, goal_distance_min=5.0, goal_distance_max=7.0, time_limit=15.0)


def test_classical_controllers_are_registered_policies():
    assert {"mpc", "social_force"} <= set(controller_names())
    assert load("mpc").controller_key == "mpc" and load("social_force").controller_key == "social_force"


def collisions(robot, config, pedestrians=None, n=12):
    return summarize(run_seeds(config, robot, list(range(n)), num_envs=n, map_pool=4, pedestrian_policy=pedestrians))


def test_classical_controllers_avoid_collisions_better_than_straight():
    # standing pedestrians in an open room: straight walks into them, the classical controllers go round
    straight = collisions("straight", OPEN, "static")
    mpc = collisions("mpc", OPEN, "static")
    force = collisions("social_force", OPEN, "static")
    assert straight["pedestrian_collisions_per_episode"]["mean"] > 0.3
    assert mpc["pedestrian_collisions_per_episode"]["mean"] < 0.5 * straight["pedestrian_collisions_per_episode"]["mean"]
    assert force["pedestrian_collisions_per_episode"]["mean"] < straight["pedestrian_collisions_per_episode"]["mean"]
    assert mpc["reached"]["rate"] >= 0.5
    # slow walkers crossing: the MPC predicts them and keeps clear
    slow = OPEN.replace(pedestrian_speed=0.5)
    assert collisions("mpc", slow)["collisions_per_episode"]["mean"] < collisions("straight", slow)["collisions_per_episode"]["mean"]
    # social-force pedestrians make room for a blind robot
    assert (collisions("straight", OPEN, "social_force")["pedestrian_collisions_per_episode"]["mean"]
            < collisions("straight", OPEN, "linear")["pedestrian_collisions_per_episode"]["mean"])


def test_mpc_finds_its_way_through_rooms_without_touching_walls():
    from evaluation_helpers import tiny_ranges

    rooms = tiny_ranges().moderate().replace(pedestrian_number=0, room_number=3, time_limit=20.0)
    mpc = collisions("mpc", rooms, n=8)
    straight = collisions("straight", rooms, n=8)
    assert mpc["wall_collisions_per_episode"]["mean"] == 0.0
    assert mpc["reached"]["rate"] > straight["reached"]["rate"]


def test_navigation_field_is_a_geodesic_distance():
    walls = np.array([[0, 0, 10, 0], [10, 0, 10, 10], [10, 10, 0, 10], [0, 10, 0, 0], [5, 0, 5, 8]], float)
    field, (x0, y0), res = navigation_field(walls, np.array([8.0, 2.0]), radius=0.5, wall_cost=0.0)

    def at(x, y):
        return field[int((y - y0) / res), int((x - x0) / res)]

    assert at(8.0, 2.0) < 0.3
    assert at(8.0, 6.0) == pytest.approx(4.0, abs=0.4)
    around = 2 * np.hypot(3.0, 6.5)  # round the end of the inner wall (radius clearance), not through it
    assert around <= at(2.0, 2.0) <= 1.12 * around  # an 8-connected grid overestimates by < 8 %


def test_matrix_cells_and_reports(tmp_path):
    result = run_matrix(["straight", "mpc"], ["static", "social_force", "mix"], OPEN,
                        Protocol(episodes=4, maps=2, num_envs=4), workers=0)
    assert result.table("success", "rate").shape == (2, 3)
    assert result.cell("mpc", None)["episodes"] == 4 and result.pedestrians == ("static", "social_force", None)
    back = MatrixResult.from_dict(json.loads(json.dumps(result.to_dict())))
    assert back.cells == tuple(tuple(c) for c in json.loads(json.dumps(result.to_dict()))["cells"])
    paths = write_report(result, tmp_path)
    text = paths["markdown"].read_text()
    assert "| mpc |" in text and "mix" in text and paths["png"].stat().st_size > 1000
    assert label("ga3c-cadrl:/x/network_01900000") == "GA3C-CADRL" and label("runs/ppo/policy.pt") == "ppo"
    assert "Success" in to_markdown(result)
    # the ceiling of each column of scripted walkers; none for the reacting social force crowd
    static, social, mix = result.ceilings
    assert social is None and static["episodes"] == mix["episodes"] == 4
    assert back.ceilings[0]["certified"]["count"] == static["certified"]["count"]
    assert "**ceiling**" in text and "no ceiling (reactive)" in text and "fraction of the ceiling" in text


def test_matrix_bad_input():
    with pytest.raises(ValueError, match="unknown policy spec 'nope'"):
        run_matrix(["straight"], ["nope"], OPEN, Protocol(episodes=2))
    with pytest.raises(ValueError, match="no robot"):
        run_matrix([], ["static"], OPEN, Protocol(episodes=2))


def test_mpc_walks_to_a_far_goal_on_a_plane_without_walls():
    # without walls the navigation grid spans only the goal's surroundings: beyond it the field must
    # keep pointing home (it once went flat there, and the MPC stood still in the open arena)
    plane = OPEN.replace(map_family="open", pedestrian_number=0, arena_size=12.0, goal_distance_min=8.0,
                         goal_distance_max=10.0, time_limit=20.0)
    mpc = collisions("mpc", plane, n=6)
    assert mpc["reached"]["rate"] == 1.0
    assert mpc["time_to_goal"]["mean"] < 1.3 * 10.0 / plane.robot_speed
