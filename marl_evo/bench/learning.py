"""Learning speed: PPO end to end on `CrowdVecEnv` (collection + update), and the learner alone.

Both use the from-scratch model on the "full" observation of the GA3C-CADRL home setting
(`envs/ga3c_open_arena.toml` values) and the default PPO settings of ``policies/ppo_open_arena.toml``;
"learner alone" times ``PPO.update`` on the very batch the end-to-end run collected, so the
difference between the two rows is the simulation (stepping, observing, resetting episodes).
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


def _runner(num_envs: int, steps: int, observation: str = "full", actions: str = "continuous", checkpoint=None):
    from rsl_rl.runners import OnPolicyRunner

    from marl_evo.training import default_models
    from marl_evo.vec_env import CrowdVecEnv

    env = CrowdVecEnv(ARENA, num_envs, seed=0, observation=observation, actions=actions, map_pool=8)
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
    torch.manual_seed(0)
    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 2 if quick else 5
    runner = _runner(num_envs, steps)
    batch = num_envs * steps
    elapsed = _time_learn(runner, iterations)
    out: list[Row] = [
        (f"PPO end to end, full obs, {num_envs} envs x {steps} steps", iterations * batch / elapsed, "samples/s"),
    ]
    update = _time_update(runner, 2 if quick else 5)
    out.append((f"PPO learner alone (5 epochs x 4 minibatches), same {batch}-sample batch", batch / update, "samples/s"))
    return out


if __name__ == "__main__":  # pragma: no cover
    for name, value, unit in rows(quick=True):
        print(f"{name}: {value:,.0f} {unit}")
