"""The hierarchical navigator and the ``wp+`` policy specs."""

from __future__ import annotations

import numpy as np
import pytest

from marl_evo import EnvConfig
from marl_evo.controllers.base import Controller
from marl_evo.controllers.classical import SamplingMPC
from marl_evo.evaluation.rollout import run_episodes
from marl_evo.planning.navigator import WaypointNavigator
from marl_evo.policies.registry import GA3CPolicy, NavigatorPolicy, ScriptedPolicy, TorchPolicy, load
from marl_evo.simulation import CrowdSimulation

ROOMS = EnvConfig(room_number=4, pedestrian_number=0)


class Spy(Controller):
    """Stands still and records the goals and observations it is given."""

    def __init__(self, observation: str | None = None) -> None:
        self.observation = observation
        self.goals: list[np.ndarray] = []
        self.obs: list[np.ndarray | None] = []

    def act(self, state, mask, obs):
        self.goals.append(state.goal[mask].copy())
        self.obs.append(obs)
        return np.zeros(state.pos.shape)


def test_wp_specs_load_a_navigator_around_the_policy():
    policy = load("wp+straight", ROOMS)
    assert isinstance(policy, NavigatorPolicy) and isinstance(policy.inner, ScriptedPolicy)
    assert policy.spec == policy.controller_key == "wp+straight"
    assert policy.observation is None and not policy.walls_as_neighbours
    controller = policy.as_controller()
    assert isinstance(controller, WaypointNavigator)
    assert isinstance(load("wp+mpc", ROOMS).as_controller().inner, SamplingMPC)
    walls = load(" wp+walls+straight ", ROOMS)
    assert walls.spec == "wp+walls+straight" and walls.walls_as_neighbours
    with pytest.raises(TypeError, match="as_controller"):
        policy(np.zeros((1, 10)))


def test_wp_spec_wraps_a_shipped_checkpoint():
    policy = load("wp+policies/ppo_open_arena.pt", ROOMS)
    assert isinstance(policy.inner, TorchPolicy)
    assert policy.as_controller().inner.observation == policy.inner.observation


def test_wp_spec_wraps_the_published_network(ga3c_prefix):
    policy = load(f"wp+ga3c-cadrl:{ga3c_prefix}", ROOMS)
    assert isinstance(policy.inner, GA3CPolicy)


@pytest.mark.parametrize(
    ("spec", "match"),
    [("wp+", "wraps one policy"), ("wp+wp+mpc", "wraps one policy"), ("wp+walls+", "wraps one policy"),
     ("wp+no_such_policy", "no_such_policy"), ("wp+missing/run", "no such file")],
)
def test_bad_wp_specs_are_refused(spec, match):
    with pytest.raises(ValueError, match=match):
        load(spec, ROOMS)


def test_wrapped_controller_sees_the_waypoint_as_its_goal():
    spy = Spy("full")
    nav = WaypointNavigator(spy)
    sim = CrowdSimulation(ROOMS, 2, controllers={"nav": nav}, robot_controller="nav")
    sim.reset([100, 101])
    real = sim.state.goal[:, 0].copy()
    sim.step()
    seen = spy.goals[-1]
    np.testing.assert_allclose(seen, nav.waypoints[:, 0])
    np.testing.assert_array_equal(sim.state.goal[:, 0], real)  # the simulation keeps the real goals
    assert np.hypot(*(seen - sim.state.pos[:, 0]).T).max() <= nav.planner.lookahead + 1.0
    # the observation is built from the waypoint: its goal slice is the waypoint in the agent's frame
    obs = spy.obs[-1]
    from marl_evo.sensors.observation import FullLayout, to_frame

    layout = FullLayout(ROOMS.lidar_beams, ROOMS.max_neighbours)
    expect = to_frame(seen - sim.state.pos[:, 0], sim.state.heading[:, 0])
    np.testing.assert_allclose(obs[:, layout.goal], expect, rtol=1e-5, atol=1e-5)


def test_goal_in_sight_in_the_open_is_passed_unchanged():
    config = EnvConfig(room_number=0, pedestrian_number=0, goal_distance_min=2.0, goal_distance_max=2.5)
    spy = Spy()
    sim = CrowdSimulation(config, 1, controllers={"nav": WaypointNavigator(spy)}, robot_controller="nav")
    sim.reset([3])
    sim.step()
    np.testing.assert_allclose(spy.goals[-1], sim.state.goal[:, 0])


def test_walls_as_neighbours_fill_ga3c_slots_near_walls():
    plain, walls = Spy("ga3c"), Spy("ga3c")
    for spy, flag in ((plain, False), (walls, True)):
        sim = CrowdSimulation(ROOMS, 1, controllers={"nav": WaypointNavigator(spy, walls_as_neighbours=flag)},
                              robot_controller="nav")
        sim.reset([100])
        sim.step()
    assert plain.obs[-1][0, 0] == 0  # no pedestrians: nothing to see
    assert walls.obs[-1][0, 0] >= 1  # the walls within reach appear as agents
    np.testing.assert_array_equal(plain.obs[-1][0, 1:5], walls.obs[-1][0, 1:5])


def test_wp_straight_reaches_goals_in_rooms_that_straight_does_not():
    straight = run_episodes(ROOMS, "straight", 12, 100, num_envs=12)
    planned = run_episodes(ROOMS, "wp+straight", 12, 100, num_envs=12)
    reached_straight = sum(r.reached for r in straight)
    reached_planned = sum(r.reached for r in planned)
    assert reached_planned >= 11 and reached_planned >= reached_straight + 3
    assert any(p.reached and not s.reached for p, s in zip(planned, straight))


def test_wp_policies_drive_pedestrians_too():
    config = EnvConfig(room_number=2, pedestrian_number=3)
    records = run_episodes(config, "wp+mpc", 2, 0, pedestrian_policy="wp+straight", num_envs=2)
    assert len(records) == 2 and all(r.steps > 0 for r in records)


def test_mpc_with_a_plan_uses_it_and_without_keeps_its_field():
    sim = CrowdSimulation(ROOMS, 1, robot_controller="mpc")
    sim.reset([100])
    mpc = SamplingMPC()
    mask = np.zeros(sim.state.present.shape, bool)
    mask[0, 0] = True
    a = mpc.act(sim.state, mask, None)
    b = SamplingMPC().act(sim.state, mask, None, cost_to_go=None)
    np.testing.assert_array_equal(a, b)
    target = sim.state.pos[0, 0] + np.array([0.0, -3.0])  # a cost-to-go that pulls straight down
    c = mpc.act(sim.state, mask, None, cost_to_go=lambda p: np.hypot(p[..., 0] - target[0], p[..., 1] - target[1]))
    heading = sim.state.heading[0, 0] + c[0, 0, 1]
    assert c[0, 0, 0] == 0.0 or np.sin(heading) < np.sin(sim.state.heading[0, 0]) + 1e-9


def test_plan_goal_in_sight_is_the_waypoint_at_staircase_doorways():
    # the static suite's 5-room path leaves the first room into a staircase corridor: the plan point in
    # sight of the robot's disc was handed to the gap planner, whose wider disc did not see it, and its
    # waypoint led back into the room (the robot circled there until the time limit); now it is taken
    from marl_evo.evaluation.suites import _run, _tasks, load_suite

    suite = load_suite("static")
    (task,) = _tasks(suite, 3, suite.cells[5:6])
    assert task.cell.name == "5 rooms, convexity 1"
    outcomes, _ = _run(load("wp+straight", task.config), task.config, task.scenarios, 3)
    assert all(o["reached"] for o in outcomes)
