"""Evaluation: batched rollouts over seeded episodes, with success, collision and PerfScore statistics."""

from marl_evo.evaluation.rollout import EpisodeRecord, evaluate, run_episodes, summarize, wilson_interval

__all__ = ["EpisodeRecord", "evaluate", "run_episodes", "summarize", "wilson_interval"]
