"""The steering over a space-time field (`marl_evo.oracle.steer.steer`): its choice with no safe action."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_evo.oracle.steer import UNSAFE, steer

SPEEDS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
TURNS = np.linspace(-1.0, 1.0, 7)


def _cornered(ped_xy: tuple[float, float], evade: bool):
    """A robot at the origin heading +x with a pedestrian overlapping every position it can reach next."""
    hold = 2
    horizon = 2 + hold
    ped = np.tile(np.array(ped_xy, float), (horizon + 1, 1, 1))  # [horizon + 1, 1, 2], standing
    field = np.full((horizon + 1, 20, 20), 5, np.int16)
    fallback = np.full((20, 20), 5, np.int16)
    walls = np.array([[50.0, 50.0, 51.0, 50.0]])
    speed, turn, score = steer(0.0, 0.0, 0.0, 1.0, math.pi / 6, 0.5, 0.2, SPEEDS, TURNS, hold, ped,
                               np.array([0.4]), np.full(horizon + 1, 0.05), walls, 0.02, 10.0, 0.0, 0.3,
                               field, 0, fallback, -2.0, -2.0, 0.2, 1.0, 3, evade)
    clearance = math.hypot(speed * 0.2 * math.cos(turn) - ped_xy[0], speed * 0.2 * math.sin(turn) - ped_xy[1]) - 0.9
    return speed, turn, score, clearance


@pytest.mark.parametrize("ped_xy", [(0.3, 0.0), (0.2, 0.25), (0.1, -0.3), (-0.2, 0.1)])
def test_with_no_safe_action_evade_keeps_the_most_clearance(ped_xy):
    _, _, score, plain = _cornered(ped_xy, evade=False)
    assert score >= UNSAFE  # nothing is safe
    _, _, _, evading = _cornered(ped_xy, evade=True)
    assert evading >= plain
    # no other first action keeps more clearance at the next step
    best = max(math.hypot(v * 0.2 * math.cos(w * math.pi / 6) - ped_xy[0],
                          v * 0.2 * math.sin(w * math.pi / 6) - ped_xy[1]) - 0.9 for v in SPEEDS for w in TURNS)
    assert evading == pytest.approx(best, abs=1e-9)
