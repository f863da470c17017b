"""The static suite's runs start and end with the config's start clearance from the walls."""

from __future__ import annotations

import numpy as np

from marl_evo.evaluation.suites import _tasks, load_suite


def test_longest_path_ends_keep_the_start_clearance_from_walls():
    suite = load_suite("static")
    (task,) = _tasks(suite, 1, suite.cells[:1])
    robot = task.scenarios[0].agents[0]
    gaps = task.scenarios[0].map.distance_to_walls(np.stack([robot.position, robot.goal])) - robot.radius
    assert np.all(gaps >= task.config.start_clearance - 1e-9)  # the path's ends lie in room corners
