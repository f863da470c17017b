"""The report of `marl-evo evaluate`: per config its summary and episodes (with ``solvable`` beside the
ceiling of the same episodes, when asked), pooled over configs when there are several; its Markdown
form; the episodes' trajectories as one .npz."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from marl_evo.evaluation.rollout import EpisodeRecord, format_summary, summarize
from marl_evo.oracle.ceiling import against_ceiling, summarize_ceilings
from marl_evo.oracle.store import kept_ceilings

__all__ = ["add_ceiling", "evaluation_report", "report_markdown", "save_trajectories"]


def evaluation_report(policy: str, pedestrian_policy: str | None, points: Sequence[Any],
                      config_files: Sequence[str | None], records: Mapping[str, Sequence[EpisodeRecord]], *,
                      first_seed: int, episodes: int, maps: int | None, map_pool: int | None, end_on_collision: bool,
                      wall_time_s: float, ceiling: bool = False, ceiling_cache: str | None = None,
                      ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(report, runs): the JSON report of ``records`` (per point, in order; one run per point, named by its
    config file), and its runs. With ``ceiling``, each run and the report have the ceiling of the same
    episodes beside their success, and every episode its ``solvable``."""
    runs = []
    for point, path in zip(points, config_files):
        recs = records[point.key]
        runs.append({
            "config_file": path,
            "config": point.config.replace(end_on_collision=end_on_collision).to_dict(),
            "summary": summarize(recs),
            "episodes": [dict(r.to_dict(), success=r.success) for r in recs],
        })
        if ceiling:
            add_ceiling(runs[-1], point.config, recs, map_pool=map_pool, maps=maps, cache_dir=ceiling_cache)
    everything = [r for point in points for r in records[point.key]]
    report = {
        "policy": policy,
        "pedestrian_policy": pedestrian_policy,
        "seeds": [first_seed, first_seed + episodes - 1],
        "maps": maps,
        "map_pool": map_pool,
        "end_on_collision": end_on_collision,
        "wall_time_s": wall_time_s,
    }
    if len(runs) == 1:
        report.update(config_file=runs[0]["config_file"], config=runs[0]["config"], summary=runs[0]["summary"],
                      episodes=runs[0]["episodes"])
        if ceiling:
            report["ceiling"] = runs[0]["ceiling"]
    else:
        report.update(summary=summarize(everything), runs=runs)
        if ceiling:
            kept = [c for run in runs for c in run["_ceilings"]]
            report["ceiling"] = dict(against_ceiling([r.success for r in everything], kept),
                                     summary=summarize_ceilings(kept))
    for run in runs:
        run.pop("_ceilings", None)
    return report, runs


def add_ceiling(run: dict[str, Any], config: Any, records: Sequence[EpisodeRecord], *, map_pool: int | None,
                maps: int | None, cache_dir: str | None) -> None:
    """The ceiling of the same episodes beside the run's figures, and ``solvable`` in every episode."""
    seeds = [r.seed for r in records]
    ceilings = kept_ceilings(config, seeds, map_pool=map_pool, maps=maps, cache_dir=cache_dir)
    run["ceiling"] = dict(against_ceiling([r.success for r in records], ceilings),
                          summary=summarize_ceilings(ceilings))
    run["_ceilings"] = ceilings
    for episode, c in zip(run["episodes"], ceilings):
        episode["solvable"] = c.solvable


def report_markdown(report: Mapping[str, Any], runs: Sequence[Mapping[str, Any]]) -> str:
    """The report as Markdown: the protocol, then each config's summary."""
    lines = [f"# Evaluation of `{report['policy']}`", "",
             f"Seeds {report['seeds'][0]}..{report['seeds'][1]}; pedestrians: {report['pedestrian_policy'] or 'the config mix'}; "
             + ("episodes end at the first collision." if report["end_on_collision"] else "collisions counted, episodes go on."),
             ""]
    for run in runs:
        lines += [f"## {run['config_file'] or 'built-in defaults'}", "", "```", format_summary(run["summary"]), "```", ""]
    return "\n".join(lines)


def save_trajectories(path: str, points: Sequence[Any], records: Mapping[str, Sequence[EpisodeRecord]]) -> None:
    """One .npz: for config i and seed s, arrays ``c{i}_s{s}_positions`` [T+1, n, 2], ``_headings``,
    ``_radius``, ``_goal`` and ``_walls``."""
    arrays = {}
    for i, point in enumerate(points):
        for r in records[point.key]:
            t = r.trajectory
            stem = f"c{i}_s{r.seed}"
            arrays[f"{stem}_positions"] = t.positions
            arrays[f"{stem}_headings"] = t.headings
            arrays[f"{stem}_radius"] = t.radius
            arrays[f"{stem}_goal"] = t.goal
            arrays[f"{stem}_walls"] = t.walls
    np.savez_compressed(path, **arrays)
