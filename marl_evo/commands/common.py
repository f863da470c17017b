"""Helpers the evaluation sub-commands share: executor options, policy discovery, spec lists, reading reports."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from marl_evo.executors import import_ray


def add_executor_arguments(p: argparse.ArgumentParser, workers: int | None = None, why: str = "") -> None:
    """--executor, --workers, --address and --no-progress. ``workers`` is the default (None: the CPU
    count, the default of the commands that run many independent chunks); a command whose default
    differs says ``why`` in its help."""
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where chunks run: a local process pool (default) or Ray (optional extra: "
                   "pip install \"marl-evo[ray]\")")
    default = "the CPU count" if workers is None else str(workers)
    if workers is not None and not why:
        raise ValueError("add_executor_arguments: a default other than the CPU count needs its reason")
    p.add_argument("--workers", type=int, default=workers,
                   help=f"worker processes (local) or CPUs of a local Ray cluster (default: {default}"
                   f"{', ' + why if why else ''}; 0 = in this process; the results are the same for any number)")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local cluster)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_executor_arguments(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 0:
        raise ValueError(f"--workers {args.workers}: expected a non-negative integer")
    if args.address and args.executor != "ray":
        raise ValueError("--address is for --executor ray")
    if args.executor == "ray":
        import_ray()  # a clear error now, before any work, if Ray is not installed


def split_specs(text: str | None) -> list[str]:
    """Comma-separated policy specs, stripped, empty entries dropped."""
    return [s.strip() for s in (text or "").split(",") if s.strip()]


def shipped_policies(root: str | Path | None = None) -> list[str]:
    """Trained checkpoints the project ships under ``policies/`` (run folders with a policy.pt, or .pt
    files), as policy specs that drive each as it was trained (``wp+`` for a waypoint-trained policy)."""
    from marl_evo.policies.registry import as_trained  # lazy: torch

    base = Path(root) if root is not None else Path(__file__).resolve().parents[2] / "policies"
    if not base.is_dir():
        return []
    found = sorted({str(p.parent) for p in base.glob("*/policy.pt")} | {str(p) for p in base.glob("*.pt")})
    return [as_trained(p) for p in found]


FILE_OUTPUTS = frozenset({"maps", "map", "render", "curriculum-plot"})
"""Commands whose ``--out`` is a file to write; every other command's ``--out`` is a folder."""
FILE_OPTIONS = ("json", "markdown", "png", "trajectories")
"""Options that name a file a command writes (where it has them)."""


def check_output_path(command: str, option: str, value: str | None, kind: str) -> None:
    """A ValueError naming ``option`` and the path unless ``value`` can be written as a ``kind`` ("folder"
    or "file"): a folder that is an existing file, a file that is an existing folder, a path inside a
    file, or one whose nearest existing folder is not writable. Checked before any work starts; a file's
    missing folders are made then, so that writing it after the work cannot fail on them."""
    if value is None:
        return
    path = Path(value).expanduser()
    if kind == "folder" and path.exists() and not path.is_dir():
        raise ValueError(f"{option} {value}: is an existing file; {command} writes a folder there (give a folder)")
    if kind == "file" and path.is_dir():
        raise ValueError(f"{option} {value}: is an existing folder; {command} writes a file there (give a file name)")
    parent = path if (kind == "folder" and path.is_dir()) else path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {value}: {parent} is a file, so nothing can be written inside it")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {value}: {parent} is not writable")
    if kind == "file":
        path.parent.mkdir(parents=True, exist_ok=True)


def read_report(path: str) -> dict:
    """A report of `marl-evo evaluate --json`; a ValueError names a missing or unreadable file."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{path}: no such file (expected a report of `marl-evo evaluate --json`)")
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
