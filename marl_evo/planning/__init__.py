"""Hierarchical navigation: a global planner on the known map, the gap waypoint planner on the lidar
scan (the paper's appendix "Local Waypoint Planner"), and a navigator that hands any robot policy the
waypoint as its goal."""

from marl_evo.planning.gap_planner import (
    GAP_MERGED,
    GAP_RADIAL,
    GAP_SWEPT,
    Gaps,
    find_gaps,
    gap_waypoints,
    reachable,
)
from marl_evo.planning.global_planner import (
    GlobalPlanner,
    map_from_walls,
    plan_path,
    polyline_length,
    resample,
)

__all__ = [
    "GAP_MERGED",
    "GAP_RADIAL",
    "GAP_SWEPT",
    "Gaps",
    "GlobalPlanner",
    "find_gaps",
    "gap_waypoints",
    "map_from_walls",
    "plan_path",
    "polyline_length",
    "reachable",
    "resample",
]
