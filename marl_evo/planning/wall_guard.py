"""A lidar-only wall guard: shorten a step that would run the agent's disc into a wall of its scan.

Walls stand still, so a wall contact can be prevented from what the scan shows now: the simulator
moves an agent's disc along a straight segment of length speed x dt in the direction of its new heading
(`marl_evo.world.core.step_world`), and a disc that keeps radius + margin from every point the scan hit
along that segment touches no wall (up to what falls between two beams, which the margin covers). The
guard gives every action the largest speed, at most the commanded one, at which that holds; turning is
never limited (a disc turning in place touches nothing). An agent already within the margin of a wall
point ahead stops; one moving away from it is not held back.

It reads only the agent's own walls-only scan (the one the hierarchical navigator plans its waypoints
on), no map and no privileged state: a safety layer any robot with a lidar has.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GUARD_MARGIN", "free_travel", "guard_speeds"]

GUARD_MARGIN = 0.01
"""Clearance [m] kept from every scan hit beyond the disc's radius: two neighbouring beams of a
360-beam scan are 1.7 cm apart at 1 m, so a convex wall corner between them stays outside the margin."""


def free_travel(ranges: np.ndarray, direction: np.ndarray, radius: np.ndarray, max_range: float,
                margin: float = GUARD_MARGIN) -> np.ndarray:
    """How far [M] each disc can move straight along ``direction`` before it comes within ``radius +
    margin`` of a point its scan hit.

    Args:
        ranges [M, B]: the scans, beam b at angle 2 pi b / B from the agent's heading; a beam at
            ``max_range`` (or beyond) hit nothing.
        direction [M]: the motion's angle from the agent's heading [rad].
        radius [M]: the discs' radii [m].

    Returns:
        [M] the travel [m] (inf where no hit is in the way; 0 where a hit ahead is already within the
        clearance).
    """
    ranges = np.asarray(ranges, np.float64)
    b = ranges.shape[1]
    beam = 2.0 * np.pi * np.arange(b) / b
    rel = beam[None, :] - np.asarray(direction, np.float64)[:, None]  # each hit's angle from the motion
    along = ranges * np.cos(rel)
    across = ranges * np.sin(rel)
    clear = (np.asarray(radius, np.float64) + margin)[:, None]
    blocking = (ranges < max_range) & (along > 0.0) & (np.abs(across) < clear)
    reach = along - np.sqrt(np.maximum(clear * clear - across * across, 0.0))
    return np.where(blocking, np.maximum(reach, 0.0), np.inf).min(axis=1, initial=np.inf)


def guard_speeds(ranges: np.ndarray, speed: np.ndarray, turn: np.ndarray, radius: np.ndarray, dt: np.ndarray,
                 max_range: float, margin: float = GUARD_MARGIN) -> np.ndarray:
    """The guarded speeds [M]: ``speed`` (already within the agents' limits), cut where the step of
    ``speed`` x ``dt`` along the new heading (``turn`` from the current one) would bring the disc within
    ``radius + margin`` of a scan hit."""
    travel = free_travel(ranges, turn, radius, max_range, margin)
    speed = np.asarray(speed, np.float64)
    return np.minimum(speed, travel / np.asarray(dt, np.float64))
