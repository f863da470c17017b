"""Benchmark rows: env-steps per second of the PettingZoo env and of the batched core.

Both run the paper's hardest training config (4 rooms, 18 pedestrians at 2 m/s, policy 0.8, 360
beams) with random robot actions drawn before timing. "step" figures time the step and the robot's
observation; "with resets" figures include starting new episodes when they end (the batched core
then draws maps from a pool of 64, as training does). "scenario drawing" times starting one episode
alone (maps from a warm pool).
"""

from __future__ import annotations

import time

import numpy as np

from marl_evo.config import paper_ranges
from marl_evo.crowd_env import ROBOT_NAME, CrowdNavParallelEnv
from marl_evo.sensors.observation import reads_memory
from marl_evo.simulation import CrowdSimulation
from marl_evo.world.scenario import build_scenario


def _hardest():
    return paper_ranges().hardest()


def _open_arena():
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.bench.learning import ARENA

    return ARENA


def pettingzoo_steps_per_second(steps: int) -> tuple[float, float]:
    """(steps/s of step() alone, steps/s including resets) for the PettingZoo env."""
    env = CrowdNavParallelEnv(_hardest())
    rng = np.random.default_rng(0)
    actions = np.stack([rng.uniform(0, 1.0, steps), rng.uniform(-0.5, 0.5, steps)], 1).astype(np.float32)
    env.reset(seed=0)
    step_time = reset_time = 0.0
    seed = 0
    for k in range(steps):
        t0 = time.perf_counter()
        env.step({ROBOT_NAME: actions[k]})
        t1 = time.perf_counter()
        step_time += t1 - t0
        if not env.agents:
            seed += 1
            env.reset(seed=seed)
            reset_time += time.perf_counter() - t1
    return steps / step_time, steps / (step_time + reset_time)


def batched_steps_per_second(num_envs: int, steps: int, observation: str = "full") -> tuple[float, float]:
    """(env-steps/s of step + observe, env-steps/s including auto-resets) for the batched core; with
    ``observation = "full+memory"`` the simulation keeps the robot's tracks as well."""
    sim = CrowdSimulation(_hardest(), num_envs, map_pool=64, track_neighbours=reads_memory(observation))
    sim.reset(list(range(num_envs)))
    rng = np.random.default_rng(0)
    actions = np.zeros((steps, num_envs, sim.num_agents, 2))
    actions[..., 0, 0] = rng.uniform(0, 1.0, (steps, num_envs))
    actions[..., 0, 1] = rng.uniform(-0.5, 0.5, (steps, num_envs))
    robot = np.zeros((num_envs, sim.num_agents), bool)
    robot[:, 0] = True
    step_time = reset_time = 0.0
    next_seed = num_envs
    for k in range(steps):
        t0 = time.perf_counter()
        result = sim.step(actions[k])
        sim.observe(robot, observation)
        t1 = time.perf_counter()
        step_time += t1 - t0
        done = np.flatnonzero(result.done[:, 0])
        if len(done):
            sim.reset(list(range(next_seed, next_seed + len(done))), done)
            next_seed += len(done)
            reset_time += time.perf_counter() - t1
    return num_envs * steps / step_time, num_envs * steps / (step_time + reset_time)


def scenario_ms(config, count: int) -> float:
    """Milliseconds to draw one episode's scenario (map from a warm pool of 64, agents and their plans)."""
    for seed in range(64):
        build_scenario(config, seed, map_pool=64)  # fill the map cache
    t0 = time.perf_counter()
    for seed in range(1000, 1000 + count):
        build_scenario(config, seed, map_pool=64)
    return (time.perf_counter() - t0) / count * 1e3


def rows(quick: bool = False) -> list[tuple[str, float, str]]:
    pz_steps = 200 if quick else 1500
    batch_steps = 30 if quick else 300
    batched_steps_per_second(8, 5)  # warm the compiled kernels
    pz, pz_reset = pettingzoo_steps_per_second(pz_steps)
    b1, b1_reset = batched_steps_per_second(1, batch_steps * 4)
    b64, b64_reset = batched_steps_per_second(64, batch_steps)
    b64_memory, _ = batched_steps_per_second(64, batch_steps, "full+memory")
    return [
        ("PettingZoo env, hardest config, step", pz, "steps/s"),
        ("PettingZoo env, hardest config, with resets", pz_reset, "steps/s"),
        ("batched core E=1, step + robot observation", b1, "env-steps/s"),
        ("batched core E=64, step + robot observation", b64, "env-steps/s"),
        ("batched core E=64, with auto-resets (map pool 64)", b64_reset, "env-steps/s"),
        ("batched core E=64, step + robot full+memory observation (tracks kept)", b64_memory, "env-steps/s"),
        ("scenario drawing, hardest config (18 pedestrians, map from the pool)", scenario_ms(_hardest(), 20 if quick else 200), "ms"),
        ("scenario drawing, 12 m square, 10 linear walkers (the learning rows' setting)", scenario_ms(_open_arena(), 20 if quick else 200), "ms"),
    ]
