"""A run's learning curves against environment steps: what its training episodes did (TensorBoard's
``Episode/success`` and ``Episode/collision``, the stochastic policy on the training configs), the
imitation rounds (``imitation/imitation.jsonl``: the mixture of teacher and student that drove them),
and validation points measured apart (the deterministic policy on held-out episodes).

Steps count the run's environment steps as its budget does: an imitation phase's steps come first, PPO's
follow them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import load_toml
from marl_evo.training.curriculum import training_steps
from marl_evo.training.imitation import DIR_NAME, LOG_NAME, start_steps

__all__ = ["plot_learning_curves", "training_curves"]


def training_curves(run_dir: str | Path) -> dict[str, Any]:
    """``{"steps": [...], "success": [...], "collision": [...]}`` of the PPO iterations (TensorBoard's
    episode means per iteration, steps after the imitation phase) and ``"imitation"``: its rounds."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_dir = Path(run_dir)
    config = load_toml(run_dir / "config.toml")
    offset = start_steps(config)
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    out: dict[str, Any] = {"steps": [], "success": [], "collision": []}
    tags = set(events.Tags().get("scalars", []))
    if {"Episode/success", "Episode/collision"} <= tags:
        success = {e.step: e.value for e in events.Scalars("Episode/success")}
        collision = {e.step: e.value for e in events.Scalars("Episode/collision")}
        for it in sorted(set(success) & set(collision)):
            out["steps"].append(offset + training_steps(config, it + 1))
            out["success"].append(success[it])
            out["collision"].append(collision[it])
    rounds, at = [], 0
    log = run_dir / DIR_NAME / LOG_NAME
    if log.is_file():
        for line in log.read_text(encoding="utf-8").splitlines():
            r = json.loads(line)
            at += int(r["steps"])
            rounds.append({**r, "at": at})
    out["imitation"] = rounds
    return out


def _smooth(values: Sequence[float], width: int) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if len(v) < width or width <= 1:
        return v
    kernel = np.ones(width) / width
    return np.convolve(np.pad(v, (width - 1, 0), mode="edge"), kernel, mode="valid")


def plot_learning_curves(run_dir: str | Path, out: str | Path, validation: Sequence[Mapping[str, Any]] = (),
                         title: str | None = None, smooth: int = 25) -> Path:
    """A PNG of the run's curves: training episodes' success and collision rates (a running mean over
    ``smooth`` iterations), the imitation rounds, and ``validation`` points (each ``{"steps", "success",
    "low", "high", "label"}``, drawn with their 95% intervals, and optionally ``"collision"``, the share
    of episodes with a collision, and ``"ceiling"``, the share solvable)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = training_curves(run_dir)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    steps = np.asarray(data["steps"], dtype=np.float64) / 1e6
    if len(steps):
        ax.plot(steps, _smooth(data["success"], smooth), color="tab:green",
                label=f"training episodes: success (mean of {smooth} iterations)")
        ax.plot(steps, _smooth(data["collision"], smooth), color="tab:red",
                label="training episodes: any collision")
    if data["imitation"]:
        at = np.array([r["at"] for r in data["imitation"]]) / 1e6
        ax.plot(at, [r["success"] for r in data["imitation"]], "o--", color="tab:green", alpha=0.6,
                label="imitation rounds: success of the episodes driven (teacher share falling)")
        ax.plot(at, [r["collision"] for r in data["imitation"]], "o--", color="tab:red", alpha=0.6)
        ax.axvline(at[-1], color="grey", lw=0.8, ls=":")
        ax.text(at[-1], 0.01, " PPO starts", color="grey", fontsize=8, va="bottom",
                transform=ax.get_xaxis_transform())
    for point in validation:
        x = float(point["steps"]) / 1e6
        y = float(point["success"])
        ax.errorbar([x], [y], yerr=[[y - float(point["low"])], [float(point["high"]) - y]], fmt="s",
                    color="black", capsize=3)
        ax.annotate(str(point.get("label", "")), (x, y), textcoords="offset points", xytext=(6, -10), fontsize=8)
        if point.get("collision") is not None:
            ax.plot([x], [float(point["collision"])], "s", color="tab:red", mfc="none")
        if point.get("ceiling") is not None:
            ax.plot([x], [float(point["ceiling"])], "_", color="tab:blue", ms=14, mew=2)
    if validation:
        ax.plot([], [], "s", color="black", label="validation: collision-free success [95% Wilson] (deterministic)")
        if any(p.get("collision") is not None for p in validation):
            ax.plot([], [], "s", color="tab:red", mfc="none", label="validation: episodes with any collision")
        if any(p.get("ceiling") is not None for p in validation):
            ax.plot([], [], "_", color="tab:blue", ms=14, mew=2, label="validation: solvable (the ceiling)")
    ax.set_xlabel("environment steps [millions] (imitation first, then PPO)")
    ax.set_ylabel("share of episodes")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right", framealpha=0.9)
    ax.set_title(title or Path(run_dir).name)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
