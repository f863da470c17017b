"""Paired differences between two policies' evaluations of the same episodes.

Two reports of `marl-evo evaluate --json` over the same configs and seeds (the same episodes, bit for
bit) differ by noise far less than two independent draws do: every episode is run by both. The
difference of a per-episode outcome (success, by default) is reported with a 95% bootstrap interval
over configs (every config's episodes resampled together, so that configs that are hard for both do
not count as many independent points), the form every paired figure of the docs takes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["OUTCOMES", "format_paired", "paired_difference", "report_episodes", "same_episodes"]

OUTCOMES = ("success", "reached", "perfscore", "wall_collisions", "pedestrian_collisions")
"""Per-episode fields a paired difference can be taken of."""


def report_episodes(report: Mapping[str, Any]) -> list[tuple[int, int, Mapping[str, Any]]]:
    """(config index, seed, episode) of every episode of an evaluation report (one config or several runs)."""
    runs = report.get("runs")
    if runs is None:
        if "episodes" not in report:
            raise ValueError("not a report of `marl-evo evaluate --json`: it has neither 'episodes' nor 'runs'")
        runs = [report]
    return [(k, int(ep["seed"]), ep) for k, run in enumerate(runs) for ep in run["episodes"]]


def same_episodes(a: Sequence[tuple[int, int, Any]], b: Sequence[tuple[int, int, Any]], what: str = "the two reports") -> None:
    """A ValueError unless two `report_episodes` lists are of the same (config, seed) episodes in order."""
    keys_a, keys_b = [(k, s) for k, s, _ in a], [(k, s) for k, s, _ in b]
    if keys_a != keys_b:
        raise ValueError(f"{what} are not of the same episodes ({len(keys_a)} and {len(keys_b)} episodes, "
                         "or other configs or seeds): run both with the same --config/--set, --episodes and --seed")


def _aligned(a: Mapping[str, Any], b: Mapping[str, Any], outcome: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if outcome not in OUTCOMES:
        raise ValueError(f"outcome {outcome!r}: expected one of {list(OUTCOMES)}")
    ea, eb = report_episodes(a), report_episodes(b)
    same_episodes(ea, eb)
    keys_a = [(k, s) for k, s, _ in ea]
    va = np.array([float(ep[outcome]) for _, _, ep in ea])
    vb = np.array([float(ep[outcome]) for _, _, ep in eb])
    groups = np.array([k for k, _ in keys_a])
    return va, vb, groups


def paired_difference(a: Mapping[str, Any], b: Mapping[str, Any], outcome: str = "success", *,
                      resamples: int = 10_000, seed: int = 0, by: str = "config") -> dict[str, Any]:
    """Mean of ``outcome`` in ``a`` and in ``b`` and of the per-episode difference a - b, with a 95%
    bootstrap interval over configs (``by = "config"``; a single-config report: over episodes) or over
    episodes (``by = "episode"``). Also how many episodes either alone got right (for success)."""
    if by not in ("config", "episode"):
        raise ValueError(f"by = {by!r}: expected 'config' or 'episode'")
    if resamples < 100:
        raise ValueError(f"resamples = {resamples}: expected at least 100")
    va, vb, groups = _aligned(a, b, outcome)
    if len(va) == 0:
        raise ValueError("the reports hold no episodes")
    if by == "episode" or len(np.unique(groups)) == 1:
        groups = np.arange(len(va))
        by = "episode"
    labels, inverse = np.unique(groups, return_inverse=True)
    diff = va - vb
    sums = np.bincount(inverse, weights=diff)
    counts = np.bincount(inverse).astype(float)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(labels), (resamples, len(labels)))
    boot = sums[picks].sum(axis=1) / counts[picks].sum(axis=1)
    low, high = np.quantile(boot, [0.025, 0.975])
    out = {
        "outcome": outcome, "episodes": len(va), "groups": len(labels), "by": by,
        "a": float(va.mean()), "b": float(vb.mean()), "difference": float(diff.mean()),
        "low": float(low), "high": float(high),
    }
    if outcome == "success":
        out["only_a"] = int(((va > 0) & (vb == 0)).sum())
        out["only_b"] = int(((vb > 0) & (va == 0)).sum())
    return out


def format_paired(rows: Sequence[Mapping[str, Any]], name_a: str, name_b: str) -> str:
    """A Markdown table of `paired_difference` results, one row per outcome."""
    unit = "configs" if rows and rows[0]["by"] == "config" else "episodes"
    lines = [f"| outcome | episodes ({unit} resampled) | {name_a} | {name_b} | difference [95%] |",
             "| --- | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['outcome']} | {r['episodes']} ({r['groups']}) | {r['a']:.3f} | {r['b']:.3f} | "
                     f"{r['difference']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}] |")
    return "\n".join(lines)
