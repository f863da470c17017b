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


# ------------------------------------------------------------------ curriculum training
REPO = Path(__file__).resolve().parents[2]
SHIPPED_CURRICULA = ("uniform", "fixed_hardest", "ect", "population", "learnability")
SMALL_OPTIONS = {  # the shipped files with their scoring sized for seconds-long tests
    "population": {"size": 4, "generation_every": 1, "elites": 1, "tournament": 2, "min_episodes": 2,
                   "scoring_episodes": 2, "rerank_every": 2, "ranking_episodes": 2},
    "learnability": {"refresh_every": 2, "candidates": 3, "scoring_episodes": 2, "top_k": 2},
    # a gate every full window passes (the schedule moves every few iterations), re-ranked every 2 iterations
    "ect": {"window": 4, "gate": -1000.0, "rerank_every": 32, "ranking_episodes": 2},
}


def curriculum_file(tmp_path: Path, name: str) -> Path:
    """The shipped curricula/NAME.toml (its paths made absolute) with `SMALL_OPTIONS`."""
    import tomli_w

    from marl_evo.config import load_toml

    data = load_toml(REPO / "curricula" / f"{name}.toml")
    for key in ("ranges", "ranking"):
        if isinstance(data.get(key), str) and data[key].endswith((".toml", ".json")):
            data[key] = str((REPO / "curricula" / data[key]).resolve())
    data.update(SMALL_OPTIONS.get(name, {}))
    path = tmp_path / f"{name}.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def tiny_curriculum(curriculum: Path, **changes) -> dict:
    """`tiny` on the paper's fixed parameters (rooms, 28 m arena) with a small lidar and 3 s episodes."""
    from marl_evo.config import load_toml

    env = dict(load_toml(REPO / "envs" / "paper_training.toml")["fixed"], lidar_beams=36, max_neighbours=3,
               time_limit=3.0)
    return tiny(env=env, curriculum=str(curriculum), **changes)


def curriculum_state(run_dir: Path) -> dict:
    _it, path = checkpoints(run_dir)[-1]
    return torch.load(path, weights_only=True)["infos"]["resume"]["curriculum"]


def same_state(a, b) -> bool:
    """Equal plain states (tensors compared exactly)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        return isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same_state(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same_state(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b
