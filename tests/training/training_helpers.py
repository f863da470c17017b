"""Shared pieces of the training tests: a tiny training config and checkpoint readers."""

from __future__ import annotations

from pathlib import Path

import torch

from marl_evo.training import checkpoints

TINY_ENV = {
    "map_family": "empty", "arena_size": 8.0, "pedestrian_number": 2, "pedestrian_policy": 0.0,
    "lidar_beams": 36, "max_neighbours": 3, "goal_distance_min": 3.0, "goal_distance_max": 5.0,
    "time_limit": 3.0, "reward": {"progress_weight": 0.2},
}


def tiny(**changes) -> dict:
    cfg = {
        "seed": 1, "num_envs": 2, "iterations": 3, "map_pool": 1,
        "env": dict(TINY_ENV),
        "runner": {"num_steps_per_env": 8, "save_interval": 1},
        "algorithm": {"num_learning_epochs": 1, "num_mini_batches": 2},
        "actor": {"hidden_dims": [16], "lidar_bins": 12},
        "critic": {"hidden_dims": [16], "lidar_bins": 12},
        "evaluation": {"episodes": 2, "num_envs": 2},
    }
    cfg.update(changes)
    return cfg


def write(path: Path, cfg: dict) -> Path:
    import tomli_w

    path.write_text(tomli_w.dumps(cfg))
    return path


def actor_weights(run_dir: Path) -> dict[str, torch.Tensor]:
    _it, path = checkpoints(run_dir)[-1]
    return torch.load(path, weights_only=True)["actor_state_dict"]


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
