"""Checkpoints of a training run: writing them, resuming from them, exporting the policy from them.

A checkpoint ``model_<it>.pt`` is rsl-rl's (actor, critic and optimizer state, the iteration) whose
``infos`` hold

* ``policy``: the policy description (`policy_meta`), what `export_policy` and the policy registry read;
* ``resume_format``: `RESUME_FORMAT`;
* ``resume``: one entry per state object of the runner, in `marl_evo.training.state`'s plain form:
  ``env`` (the environment's `get_state`), ``torch_rng`` (torch's RNG) and whatever `Runner.add_state`
  registered (a curriculum, say), so that a resumed run continues exactly as the uninterrupted one.

Every read is ``torch.load(..., weights_only=True)`` (rsl-rl's own ``load`` unpickles whatever the
file holds; `Runner.load` replaces it), so resuming a run folder from elsewhere runs no code from it:
a checkpoint holding anything but tensors and plain data, or the older format whose environment state
was pickled bytes, is refused with a `CheckpointError`. Checkpoints are written to a temporary file
and renamed, so a kill leaves the previous ones intact.
"""

from __future__ import annotations

import copy
import os
import pickle
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from marl_evo.controllers.action_codes import num_actions
from marl_evo.policies.registry import POLICY_FORMAT
from marl_evo.training.state import StateError, Stateful, from_plain, to_plain

__all__ = [
    "RESUME_FORMAT",
    "CheckpointError",
    "EnvState",
    "TorchRNG",
    "checkpoints",
    "export_policy",
    "policy_meta",
    "read_checkpoint",
    "resume",
    "runner_class",
]

RESUME_FORMAT = 1
"""Version of the ``resume`` layout in a checkpoint's infos."""


class CheckpointError(ValueError):
    """A checkpoint that is not resumed from: it could run code when read, or its state does not fit."""


def read_checkpoint(path: str | Path, map_location: str | None = "cpu") -> dict[str, Any]:
    """A checkpoint's contents, read without unpickling anything but tensors and plain data."""
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        lines = [line.strip() for line in str(exc).splitlines() if line.strip() and "weights_only" not in line]
        reason = (lines[-1] if lines else type(exc).__name__)[:300]
        raise CheckpointError(
            f"{path}: refused: it holds objects other than tensors and plain data, and building them could run "
            f"code; it is not loaded ({reason})"
        ) from exc


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(iteration, path) of the run's checkpoints, oldest first."""
    out = []
    for p in Path(run_dir).glob("model_*.pt"):
        m = re.fullmatch(r"model_(\d+)\.pt", p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def policy_meta(config: Mapping[str, Any], env: Any) -> dict[str, Any]:
    """The policy description stored with the actor's weights (what the registry needs to rebuild it);
    ``goal`` says "waypoint" for a policy trained on the navigator's waypoints (use it as ``wp+``)."""
    ec = config["env"]
    return {
        "format": POLICY_FORMAT,
        "version": 1,
        "observation": config["observation"],
        "actions": config["actions"],
        "obs_dim": int(env.num_obs),
        "num_actions": num_actions(config["actions"]),
        "lidar_beams": int(ec["lidar_beams"]),
        "lidar_range": float(ec["lidar_range"]),
        "max_neighbours": int(ec["max_neighbours"]),
        "max_turn": float(ec["robot_max_turn"]),
        "group": str(config["runner"]["obs_groups"]["actor"][0]),
        "actor": copy.deepcopy(config["actor"]),
        **({"goal": config["goal"]} if config.get("goal", "goal") != "goal" else {}),
    }


class EnvState:
    """An environment with ``get_state`` / ``set_state`` as a state object."""

    def __init__(self, env: Any) -> None:
        self.env = env

    def state_dict(self) -> Any:
        return self.env.get_state()

    def load_state_dict(self, state: Any) -> None:
        self.env.set_state(state)


class TorchRNG:
    """torch's global random number generator as a state object."""

    def state_dict(self) -> torch.Tensor:
        return torch.get_rng_state()

    def load_state_dict(self, state: Any) -> None:
        if not isinstance(state, torch.Tensor) or state.dtype != torch.uint8 or state.dim() != 1:
            raise StateError(f"torch RNG state: expected a 1-d uint8 tensor, got {type(state).__name__}")
        torch.set_rng_state(state)


def decode_resume(infos: Any, names: list[str], source: str) -> dict[str, Any]:
    """The state of each of ``names`` from a checkpoint's infos, validated before anything is restored."""
    if not isinstance(infos, dict):
        raise CheckpointError(f"{source}: infos is a {type(infos).__name__}, not a table")
    if "env_state" in infos:
        raise CheckpointError(
            f"{source}: its environment state is pickled bytes (infos['env_state'], the format before resume "
            "state became plain data); it is not unpickled, because that could run code. Resuming from it is "
            "refused: train into another --out folder, or remove the run folder to start over"
        )
    if infos.get("resume_format") != RESUME_FORMAT:
        raise CheckpointError(
            f"{source}: resume_format = {infos.get('resume_format')!r}; this version reads {RESUME_FORMAT}"
        )
    stored = infos.get("resume")
    if not isinstance(stored, dict) or sorted(stored) != sorted(names):
        got = sorted(stored) if isinstance(stored, dict) else type(stored).__name__
        raise CheckpointError(f"{source}: saved state for {got}; this run resumes {sorted(names)}")
    try:
        return {name: from_plain(stored[name], f"resume.{name}") for name in names}
    except StateError as exc:
        raise CheckpointError(f"{source}: {exc}") from exc


_RUNNER: type | None = None


def runner_class() -> type:
    """rsl-rl's on-policy runner with plain-data checkpoints (built on first use: rsl-rl loads lazily)."""
    global _RUNNER
    if _RUNNER is not None:
        return _RUNNER
    from rsl_rl.runners import OnPolicyRunner

    class Runner(OnPolicyRunner):
        """rsl-rl's on-policy runner whose checkpoints also hold the policy description and the state of
        every registered state object (the environment and torch's RNG by default), written atomically,
        and are read with ``weights_only=True``."""

        policy: dict[str, Any] = {}

        def __init__(self, env: Any, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
            super().__init__(env, train_cfg, log_dir=log_dir, device=device)
            self.state_objects: dict[str, Stateful] = {"env": EnvState(env), "torch_rng": TorchRNG()}

        def add_state(self, name: str, obj: Stateful) -> None:
            """Save ``obj.state_dict()`` in every checkpoint under ``name`` and restore it on resume."""
            if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                raise ValueError(f"state name {name!r}: expected an identifier")
            if name in self.state_objects:
                raise ValueError(f"state name {name!r} is taken; registered: {sorted(self.state_objects)}")
            if not isinstance(obj, Stateful):
                raise TypeError(f"state {name!r}: {type(obj).__name__} has no state_dict / load_state_dict")
            self.state_objects[name] = obj

        def save(self, path: str, infos: dict | None = None) -> None:
            resume_state = {n: to_plain(o.state_dict(), f"resume.{n}") for n, o in self.state_objects.items()}
            infos = {**(infos or {}), "policy": self.policy, "resume_format": RESUME_FORMAT, "resume": resume_state}
            tmp = f"{path}.tmp"
            super().save(tmp, infos)
            os.replace(tmp, path)

        def load(
            self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None
        ) -> dict:
            """rsl-rl's ``load`` reading with ``weights_only=True``, then every state object restored."""
            return self.load_data(read_checkpoint(path, map_location), str(path), load_cfg, strict)

        def load_data(self, data: dict, source: str, load_cfg: dict | None = None, strict: bool = True) -> dict:
            """Restore a checkpoint read by `read_checkpoint`: its state is checked in full first, so a
            refused checkpoint changes nothing."""
            if not isinstance(data, dict):
                raise CheckpointError(f"{source}: holds a {type(data).__name__}, not a checkpoint table")
            infos = data.get("infos")
            states = decode_resume(infos, list(self.state_objects), source)
            if self.alg.load(data, load_cfg, strict):
                self.current_learning_iteration = data["iter"]
            for name, obj in self.state_objects.items():
                try:
                    obj.load_state_dict(states[name])
                except (TypeError, ValueError, KeyError) as exc:
                    raise CheckpointError(f"{source}: resume.{name}: {exc}") from exc
            return infos

    _RUNNER = Runner
    return Runner


def resume(runner: Any, run_dir: Path, stream: Any) -> int:
    """Load the newest readable checkpoint; returns the number of completed iterations (0: fresh). One cut
    short (unreadable) is skipped for the one before; one that is refused stops the run."""
    for _it, path in reversed(checkpoints(run_dir)):
        try:
            data = read_checkpoint(path)
        except CheckpointError:
            raise
        except Exception as exc:  # a checkpoint cut short by a kill: try the one before
            print(f"train: skipping unreadable checkpoint {path.name}: {exc}", file=stream, flush=True)
            continue
        runner.load_data(data, path.name)
        return int(runner.current_learning_iteration) + 1
    return 0


def export_policy(run_dir: str | Path, iteration: int | None = None, out: str | Path | None = None) -> Path:
    """Write a policy file (actor weights + description) from one of the run's checkpoints: the newest,
    or ``model_<iteration>.pt``; to ``out`` (default: the run's ``policy.pt``)."""
    run_dir = Path(run_dir)
    found = dict(checkpoints(run_dir))
    if not found:
        raise ValueError(f"run folder {str(run_dir)!r} has no model_*.pt checkpoint to export")
    it = max(found) if iteration is None else int(iteration)
    if it not in found:
        raise ValueError(f"run folder {str(run_dir)!r} has no model_{it}.pt; its checkpoints: {sorted(found)}")
    data = read_checkpoint(found[it])
    meta = dict(data["infos"]["policy"])
    meta["trained_iterations"] = it + 1
    actor = dict(meta.get("actor", {}))
    if actor.get("checkpoint"):  # the start weights' name, not this machine's path (the file holds the weights)
        actor["checkpoint"] = Path(str(actor["checkpoint"])).name
        meta["actor"] = actor
    out = Path(out) if out is not None else run_dir / "policy.pt"
    tmp = out.with_name(out.name + ".tmp")
    torch.save({"policy": meta, "actor_state_dict": data["actor_state_dict"]}, tmp)
    os.replace(tmp, out)
    return out
