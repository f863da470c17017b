"""PerfScore (paper, "Performance Score Formulation") as named per-step terms.

With c_s the clearance to static obstacles and c_d the clearance to the nearest other agent:

* ``goal``: +goal on the step the goal is reached (once per episode);
* ``wall``: -wall_penalty on a step whose motion was stopped by a wall (the robot cannot pass into a
  wall, so touching it is the paper's g_min < 0);
* ``pedestrian``: -(1 - exp(c_d - pedestrian_distance)) while c_d <= pedestrian_distance;
* ``progress`` (training shaping, not part of PerfScore): progress_weight x metres gained towards the goal;
* ``collision`` (training shaping, not part of PerfScore): -collision_penalty while c_d < 0 (overlap),
  and -collision_event_penalty on the step of each collision event (entering a wall contact or an
  overlap: with ``end_on_collision``, the step the episode ends).

The per-step PerfScore is goal + wall + pedestrian; the episode PerfScore is its sum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_evo.config import PerfScoreConfig

PERFSCORE_TERMS = ("goal", "wall", "pedestrian")
_DEFAULT = PerfScoreConfig()


@dataclass(frozen=True)
class StepScore:
    """Per-step terms, each shaped like the agents they were computed for."""

    goal: np.ndarray
    wall: np.ndarray
    pedestrian: np.ndarray
    progress: np.ndarray
    collision: np.ndarray

    @property
    def perfscore(self) -> np.ndarray:
        return self.goal + self.wall + self.pedestrian

    @property
    def reward(self) -> np.ndarray:
        """What a learner is trained on: PerfScore plus the shaping terms."""
        return self.perfscore + self.progress + self.collision

    def terms(self) -> dict[str, np.ndarray]:
        return {"goal": self.goal, "wall": self.wall, "pedestrian": self.pedestrian, "progress": self.progress,
                "collision": self.collision}


def pedestrian_term(dynamic_clearance: np.ndarray, distance: np.ndarray | float) -> np.ndarray:
    """-(1 - exp(c_d - d)) where c_d <= d, else 0."""
    c = np.asarray(dynamic_clearance, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        value = -(1.0 - np.exp(np.minimum(c, distance) - distance))
    return np.where(c <= distance, value, 0.0)


def perfscore_step(
    reached: np.ndarray,
    wall_contact: np.ndarray,
    dynamic_clearance: np.ndarray,
    progress: np.ndarray,
    config: PerfScoreConfig | None = None,
    *,
    goal: np.ndarray | float | None = None,
    wall_penalty: np.ndarray | float | None = None,
    pedestrian_distance: np.ndarray | float | None = None,
    progress_weight: np.ndarray | float | None = None,
    collision_penalty: np.ndarray | float | None = None,
    collision_event: np.ndarray | None = None,
    collision_event_penalty: np.ndarray | float | None = None,
) -> StepScore:
    """The terms for one step. Parameters come from ``config`` or, per environment, from arrays.
    ``collision_event`` marks the agents whose collision event (entering a wall contact or an overlap)
    happened on this step (None: none did)."""
    config = config or _DEFAULT
    goal = config.goal if goal is None else goal
    wall_penalty = config.wall_penalty if wall_penalty is None else wall_penalty
    distance = config.pedestrian_distance if pedestrian_distance is None else pedestrian_distance
    weight = config.progress_weight if progress_weight is None else progress_weight
    penalty = config.collision_penalty if collision_penalty is None else collision_penalty
    event_penalty = config.collision_event_penalty if collision_event_penalty is None else collision_event_penalty
    collision = np.where(np.asarray(dynamic_clearance) < 0, -np.asarray(penalty, dtype=np.float64), 0.0)
    if collision_event is not None:
        collision = collision - np.where(collision_event, np.asarray(event_penalty, dtype=np.float64), 0.0)
    return StepScore(
        goal=np.where(reached, goal, 0.0),
        wall=np.where(wall_contact, -np.asarray(wall_penalty, dtype=np.float64), 0.0),
        pedestrian=pedestrian_term(dynamic_clearance, distance),
        progress=np.asarray(weight, dtype=np.float64) * progress,
        collision=collision,
    )
