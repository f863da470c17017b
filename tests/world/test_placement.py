"""Starts and goals keep agents apart, and standing crowds leave the robot's way open.

Every check here is made from the drawn scenario alone (positions, radii, goals, the map's shapely
free space), independently of how the placement code draws positions.
"""

import numpy as np
import pytest
import shapely
import torch
from shapely.geometry import Point
from shapely.ops import unary_union

from marl_evo import EnvConfig, paper_ranges
from marl_evo.vec_env import CrowdVecEnv
from marl_evo.world.placement import GOAL_WALL_MARGIN, PATH_MARGIN, PlacementError
from marl_evo.world.scenario import SCRIPTED_WALKERS, build_scenario, map_for

MODES = [None, "static", "external", "straight"]
"""The config's scripted mix, standing pedestrians, and two kinds of goal-driven pedestrians."""


def sampled_configs(n: int, seed: int) -> list[EnvConfig]:
    rng = np.random.default_rng(seed)
    ranges = paper_ranges()
    return [ranges.sample(rng) for _ in range(n)]


def pairwise_gaps(points: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Surface distances between every pair of discs (inf on the diagonal)."""
    d = np.linalg.norm(points[:, None] - points[None], axis=-1) - radii[:, None] - radii[None]
    np.fill_diagonal(d, np.inf)
    return d


def check_scenario(scenario) -> None:
    config, agents = scenario.config, scenario.agents
    gap = config.start_clearance
    pos = np.array([a.position for a in agents])
    radii = np.array([a.radius for a in agents])
    assert pairwise_gaps(pos, radii).min() >= gap - 1e-9, "two start discs closer than start_clearance"
    driven = np.array([i == 0 or a.controller not in SCRIPTED_WALKERS for i, a in enumerate(agents)])
    goals = np.array([a.goal for a in agents])[driven]
    assert pairwise_gaps(goals, radii[driven]).min() >= gap - 1e-9, "two goal discs closer than start_clearance"
    if not scenario.map.walled:
        return
    boundary = scenario.map.free.boundary
    inside = shapely.contains_xy(scenario.map.free, pos[:, 0], pos[:, 1])
    assert inside.all()
    wall = shapely.distance(boundary, shapely.points(pos))
    margin = np.where(driven, GOAL_WALL_MARGIN, PATH_MARGIN)
    assert (wall >= radii + margin - 1e-6).all(), "a start closer to a wall than its radius plus margin"
    gwall = shapely.distance(boundary, shapely.points(goals))
    assert (gwall >= radii[driven] + GOAL_WALL_MARGIN - 1e-6).all()


CROWDED_FLOOR = {"static": 2.5, None: 1.5, "external": 1.5, "straight": 1.5}
"""Free floor [m^2] per pedestrian below which a crowd may not fit apart (a standing crowd: apart and
off the robot's way)."""


@pytest.mark.parametrize("mode", MODES)
def test_starts_and_goals_keep_the_clearance_in_every_mode(mode):
    """500 (config in the training ranges, seed) pairs per mode: 2,000 combinations in all. Only a
    standing crowd packed into one small room may be refused, and then with an error naming the config."""
    refused = 0
    for k, config in enumerate(sampled_configs(100, 7)):
        for seed in range(5):
            try:
                scenario = build_scenario(config, 1000 * k + seed, pedestrian_controller=mode, map_pool=2)
            except PlacementError as exc:
                assert "room_number = 1" in str(exc)
                world_map = map_for(config, 1000 * k + seed, map_pool=2)
                assert world_map.area / config.pedestrian_number < CROWDED_FLOOR[mode]
                refused += 1
                continue
            check_scenario(scenario)
    assert refused <= 10


@pytest.mark.parametrize("mode", MODES)
def test_the_open_arena_and_the_ends_of_the_ranges_keep_the_clearance(mode):
    ranges = paper_ranges()
    open_arena = EnvConfig.from_toml("envs/ga3c_open_arena.toml")
    for config in (open_arena, ranges.moderate(), ranges.hardest(), ranges.easiest()):
        for seed in range(25):
            check_scenario(build_scenario(config, seed, pedestrian_controller=mode, map_pool=4))


def test_a_larger_clearance_is_kept_too():
    config = paper_ranges().moderate().replace(start_clearance=0.8)
    for mode in MODES:
        for seed in range(20):
            check_scenario(build_scenario(config, seed, pedestrian_controller=mode, map_pool=2))


@pytest.mark.parametrize("mode", MODES)
def test_too_many_agents_for_the_space_is_an_error_that_names_the_config(mode):
    crowded = EnvConfig(map_family="empty", arena_size=4.0, pedestrian_number=40, goal_distance_min=1.0)
    with pytest.raises(PlacementError, match=r"EnvConfig\(map_family = 'empty'.*pedestrian_number = 40"):
        build_scenario(crowded, 0, pedestrian_controller=mode)


@pytest.mark.parametrize("mode", [None, "external"])
def test_one_small_room_holds_a_crowd_of_18(mode):
    """The densest corner of the training ranges: one room of 4.4-5.9 m with 18 walkers. Crowds are
    packed apart; only rooms with less than 1.5 m^2 of floor per walker may be refused."""
    config = paper_ranges().hardest().replace(room_number=1)
    refused = 0
    for seed in range(60):
        try:
            check_scenario(build_scenario(config, seed, pedestrian_controller=mode, map_pool=60))
        except PlacementError:
            assert map_for(config, seed, map_pool=60).area / config.pedestrian_number < 1.5
            refused += 1
    assert refused <= 2


def test_start_clearance_is_validated():
    with pytest.raises(ValueError, match="start_clearance"):
        EnvConfig(start_clearance=-0.1)


def test_scripted_walkers_are_drawn_0_3_m_apart_where_space_allows():
    """Where the room is not crowded, the smallest clearance does not matter: walkers keep 0.3 m."""
    config = paper_ranges().moderate()
    for seed in range(10):
        a = build_scenario(config, seed, map_pool=2)
        b = build_scenario(config.replace(start_clearance=0.0), seed, map_pool=2)
        assert all(np.array_equal(x.position, y.position) for x, y in zip(a.agents, b.agents))
        pos = np.array([x.position for x in a.agents])
        assert pairwise_gaps(pos, np.array([x.radius for x in a.agents])).min() >= 0.3 - 1e-9


def robot_reaches_goal(scenario) -> bool:
    """Independent of the grid: the robot's free space (shapely erosion) less the standing discs grown
    by the robot's radius; start and goal must lie in one connected part."""
    r = scenario.config.robot_radius
    robot = scenario.agents[0]
    free = scenario.map.free.buffer(-r) if scenario.map.walled else Point(robot.position).buffer(1e3)
    standing = [a for a in scenario.agents[1:] if a.stands]
    if standing:
        free = free.difference(unary_union([Point(a.position).buffer(a.radius + r) for a in standing]))
    parts = list(getattr(free, "geoms", [free]))
    start = [i for i, g in enumerate(parts) if g.distance(Point(robot.position)) < 1e-6]
    goal = [i for i, g in enumerate(parts) if g.distance(Point(robot.goal)) < 1e-6]
    return bool(set(start) & set(goal))


def test_every_standing_crowd_episode_is_solvable():
    """600 standing-crowd episodes: the moderate and hardest configs and configs drawn in the ranges."""
    ranges = paper_ranges()
    configs = [ranges.moderate()] * 10 + [ranges.hardest()] * 10 + sampled_configs(10, 11)
    n = 0
    for k, config in enumerate(configs):
        for seed in range(20):
            try:
                scenario = build_scenario(config, 20 * k + seed, pedestrian_controller="static", map_pool=4)
            except PlacementError:  # a standing crowd packed into one small room (see above)
                assert config.room_number == 1
                continue
            assert any(a.stands for a in scenario.agents[1:])
            assert robot_reaches_goal(scenario), f"config {k}, seed {20 * k + seed}: the goal is closed off"
            check_scenario(scenario)
            n += 1
    assert n >= 580


def test_learning_pedestrians_new_goals_keep_clear_of_other_goals_and_agents():
    config = paper_ranges().moderate().replace(pedestrian_number=8, goal_distance_min=2.0, goal_distance_max=6.0,
                                               goal_tolerance=1.0)
    env = CrowdVecEnv(config, 4, seed=3, learn_pedestrians=True, map_pool=2)
    gen = torch.Generator().manual_seed(0)
    respawned = 0
    s = env.sim.state
    for _ in range(150):
        before = s.goal.copy()
        actions = torch.rand((env.num_envs, env.num_actions), generator=gen) * 2 - 1
        actions[:, 0] = 1.0  # full speed, so that pedestrians arrive and get new goals
        env.step(actions)
        for e in range(env.num_sim_envs):
            changed = np.flatnonzero(np.any(s.goal[e] != before[e], axis=1))
            if len(changed) == 0 or 0 in changed:  # a whole new episode
                continue
            for i in changed:
                others = np.flatnonzero(s.present[e] & (np.arange(s.num_agents) != i))
                driven = others[env.sim.has_goal[e, others]]
                g_gap = np.linalg.norm(s.goal[e, driven] - s.goal[e, i], axis=1) - s.radius[e, driven] - s.radius[e, i]
                p_gap = np.linalg.norm(s.pos[e, others] - s.goal[e, i], axis=1) - s.radius[e, others] - s.radius[e, i]
                assert min(g_gap.min(), p_gap.min()) >= config.start_clearance - 1e-9
                respawned += 1
    env.close()
    assert respawned >= 10


def test_the_window_shortcut_agrees_with_labelling_the_whole_grid():
    """`robot_can_reach` skips the full labelling when no disc splits its window; it must give the
    answer the full labelling gives, on random sets of standing discs in maps of the ranges."""
    from scipy import ndimage

    from marl_evo.world import reachability

    rng = np.random.default_rng(0)
    checked = blocked = 0
    for k, config in enumerate(sampled_configs(20, 5)):
        scenario = build_scenario(config, k, map_pool=2)
        world_map, robot = scenario.map, scenario.agents[0]
        for _ in range(8):
            pos = world_map.sample_free(rng, int(rng.integers(1, 15)), 0.3)
            radii = rng.uniform(0.2, 0.5, len(pos))
            keep = np.linalg.norm(pos - robot.position, axis=1) > radii + 0.6
            keep &= np.linalg.norm(pos - robot.goal, axis=1) > radii + 0.6
            pos, radii = pos[keep], radii[keep]
            reach = radii + config.robot_radius + reachability.DISC_MARGIN
            labels, _ = ndimage.label(reachability._robot_free_cells(world_map, config.robot_radius, pos, reach))
            (sr, sc), (gr, gc) = world_map.point_cells(np.stack([robot.position, robot.goal]))
            truth = bool(labels[sr, sc] > 0 and labels[sr, sc] == labels[gr, gc])
            assert reachability.robot_can_reach(world_map, robot.position, robot.goal, config.robot_radius,
                                                pos, radii) == truth
            checked += 1
            blocked += not truth
    assert checked >= 150 and blocked > 0
