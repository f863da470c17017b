"""Learning speed: PPO end to end on `CrowdVecEnv` (collection + update), and the learner alone.

Both use the from-scratch model on the "full" observation of the GA3C-CADRL home setting
(`envs/ga3c_open_arena.toml` values) and the default PPO settings of ``policies/ppo_open_arena.toml``;
"learner alone" times ``PPO.update`` on the very batch the end-to-end run collected, so the
difference between the two is the environment side (stepping, observing, resetting episodes, acting),
shown as its own rate: the environment costs less than the learner when that rate is the higher one.
The end-to-end run is timed with scenarios prefetched in a worker process (what ``marl-evo train``
does) and without.
"""

from __future__ import annotations

import contextlib
import io
import time

import torch

from marl_evo.config import EnvConfig

Row = tuple[str, float, str]

ARENA = EnvConfig(
    map_family="empty", arena_size=12.0, room_number=0, pedestrian_number=10, pedestrian_speed=1.0,
    pedestrian_speed_spread=0.0, pedestrian_policy=0.0, goal_distance_min=8.0, goal_distance_max=10.0,
    reward={"progress_weight": 0.2},
)


def _runner(num_envs: int, steps: int, observation: str = "full", actions: str = "continuous", checkpoint=None,
            prefetch: bool = True):
    from rsl_rl.runners import OnPolicyRunner

    from marl_evo.training import default_models
    from marl_evo.vec_env import CrowdVecEnv

    env = CrowdVecEnv(ARENA, num_envs, seed=0, observation=observation, actions=actions, map_pool=8, prefetch=prefetch)
    actor, critic = default_models(observation, actions)
    if checkpoint is not None:
        actor["checkpoint"] = critic["checkpoint"] = checkpoint
    cfg = {
        "num_steps_per_env": steps,
        "save_interval": 1000,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 5, "num_mini_batches": 4},
        "actor": actor,
        "critic": critic,
    }
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    return runner


def _time_learn(runner, iterations: int) -> float:
    with contextlib.redirect_stdout(io.StringIO()):
        runner.learn(1)  # warm-up: map building, first allocations
        if runner.env.prefetcher is not None:  # and the worker started (in a long run it is ahead all along)
            runner.env.prefetcher.wait(timeout=60)
        t0 = time.perf_counter()
        runner.learn(iterations)
    return time.perf_counter() - t0


def _time_update(runner, repeats: int) -> float:
    alg = runner.alg
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        alg.update()  # the storage keeps the last rollout: every update sees the same batch
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def rows(quick: bool = False) -> list[Row]:
    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 2 if quick else 5
    batch = num_envs * steps
    out: list[Row] = []
    per_sample = {}
    for prefetch in (True, False):
        torch.manual_seed(0)
        runner = _runner(num_envs, steps, prefetch=prefetch)
        try:
            elapsed = _time_learn(runner, iterations)
            if not prefetch:
                update = _time_update(runner, 2 if quick else 5)
        finally:
            runner.env.close()
        per_sample[prefetch] = elapsed / (iterations * batch)
        how = "scenarios prefetched in a worker" if prefetch else "scenarios drawn in the loop"
        out.append((f"PPO end to end, full obs, {num_envs} envs x {steps} steps, {how}", 1 / per_sample[prefetch], "samples/s"))
    learner = update / batch
    out.append((f"PPO learner alone (5 epochs x 4 minibatches), same {batch}-sample batch", 1 / learner, "samples/s"))
    for prefetch in (True, False):
        env_cost = per_sample[prefetch] - learner  # collection: stepping, observing, resets, acting
        label = "prefetched" if prefetch else "in the loop"
        out.append((f"environment side alone (end to end minus learner), scenarios {label}",
                    1 / env_cost if env_cost > 0 else float("inf"), "samples/s"))
    return out


if __name__ == "__main__":  # pragma: no cover
    for name, value, unit in rows(quick=True):
        print(f"{name}: {value:,.0f} {unit}")
