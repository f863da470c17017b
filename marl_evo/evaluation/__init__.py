"""Evaluation: batched rollouts with per-episode metrics and intervals, evaluation plans cut into
resumable chunks, the paper's sensitivity ranking, and the policy-vs-policy matrix.

`rollout` (episodes and statistics), `plan` (points, protocols, chunks), `sensitivity` and `matrix`
(the two studies, with JSON / Markdown / PNG reports); `marl_evo.executors` runs the chunks.
"""

from marl_evo.evaluation.rollout import (
    NEAR_DISTANCE,
    EpisodeRecord,
    Trajectory,
    evaluate,
    limit_threads,
    run_episodes,
    run_seeds,
    summarize,
    wilson_interval,
)

__all__ = [
    "NEAR_DISTANCE",
    "EpisodeRecord",
    "Trajectory",
    "evaluate",
    "limit_threads",
    "run_episodes",
    "run_seeds",
    "summarize",
    "wilson_interval",
]
