"""Tiny configs, ranges and chunk functions the evaluation tests share (importable by worker processes)."""

from __future__ import annotations

import os
from pathlib import Path

from marl_evo.config import EnvConfig, VariableRanges, paper_ranges

TINY = EnvConfig(
    map_family="empty", arena_size=8.0, pedestrian_number=4, pedestrian_policy=0.0, lidar_beams=36,
    max_neighbours=3, goal_distance_min=3.0, goal_distance_max=5.0, time_limit=8.0,
)


def tiny_ranges() -> VariableRanges:
    """The paper's ranges on small, short episodes (rooms on a 16 m square, 8 s, 36 beams)."""
    data = paper_ranges().to_dict()
    data["fixed"].update(arena_size=16.0, time_limit=6.0, lidar_beams=36, max_neighbours=3,
                         goal_distance_min=2.0, goal_distance_max=5.0)
    data["ranges"]["pedestrian_number"] = {"easiest": 2, "hardest": 6}
    return VariableRanges.from_dict(data)


def square(task):
    """A chunk function for executor tests: the squares of the task's numbers."""
    return {"values": [x * x for x in task["numbers"]]}


def die_once(task):
    """Like `square`, but the first try of the task marked ``die`` kills its worker process outright."""
    marker = Path(task["marker"])
    if task.get("die") and not marker.exists():
        marker.write_text("died")
        os._exit(1)
    return square(task)
