"""The solvability oracle: which episodes can be solved at all, and a navigator that knows the future.

Scripted walkers ignore the robot, so an episode's future is fixed by (config, seed) and whether a
collision-free path to the goal exists within the time limit is decidable by a space-time search
(`marl_evo.oracle.solve`). `episode_ceilings` gives every episode's answer with a certified lower and a
proven upper bound; `OracleController` drives the certified path (privileged: it knows the future).
"""

from marl_evo.oracle.ceiling import (
    DEFAULT_REFINE,
    DEFAULT_RESOLUTION,
    EpisodeCeiling,
    episode_ceilings,
    scenario_problem,
    solve_problem,
    summarize_ceilings,
)
from marl_evo.oracle.future import PedestrianFuture, ReactivePedestrians, check_scripted, record_futures
from marl_evo.oracle.solve import CAUSES, Problem, search

__all__ = [
    "CAUSES",
    "DEFAULT_REFINE",
    "DEFAULT_RESOLUTION",
    "EpisodeCeiling",
    "PedestrianFuture",
    "Problem",
    "ReactivePedestrians",
    "check_scripted",
    "episode_ceilings",
    "record_futures",
    "scenario_problem",
    "search",
    "solve_problem",
    "summarize_ceilings",
]
