"""The complex suite's pedestrians that step out of walls are drawn for each goal's fixed route."""

from __future__ import annotations

import numpy as np

from marl_evo.evaluation.suites import _tasks, load_suite
from marl_evo.world.stepping_out import _route


def test_complex_suite_walkers_step_out_across_the_fixed_route():
    suite = load_suite("complex")
    assert all(c.config.hidden_pedestrians == 4 for c in suite.cells)
    task = _tasks(suite, 2, suite.cells[:1])[0]
    for scenario in task.scenarios:
        robot = scenario.agents[0]
        points, _ = _route(scenario.map, tuple(robot.position.tolist()), tuple(robot.goal.tolist()),
                           scenario.config.robot_radius)
        hidden = [a for a in scenario.agents[1:] if a.controller == "random_walk" and a.plan.speed == 0.0]
        assert len(hidden) == 4
        for a in hidden:
            walk = a.position + np.linspace(0.0, 1.0, 200)[:, None] * (a.plan.waypoints[0] - a.position)
            assert np.min(np.linalg.norm(walk[:, None] - points[None], axis=-1)) <= 0.1
            assert 0.0 < a.plan.period < task.config.time_limit
