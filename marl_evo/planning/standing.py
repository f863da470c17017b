"""Which agents stand still: the navigator plans around them as temporary obstacles.

A standing pedestrian is in the robot's scan and its neighbour observation, so the robot can tell it
has not moved for a while. `StandingTracker` keeps, per environment slot and agent, the position where
the agent last moved and the time since; an agent that stayed within ``still_distance`` of that anchor
for ``still_time`` seconds counts as standing until it leaves it again. Episodes reset their slots.
"""

from __future__ import annotations

import numpy as np

from marl_evo.world.state import WorldState

__all__ = ["StandingTracker"]


class StandingTracker:
    """Still-time of every agent of a batch of environments, from the positions it is shown each step.

    Args:
        still_time: seconds without moving after which an agent counts as standing.
        still_distance: an agent that stays within this distance [m] of where it stopped is not moving.
    """

    def __init__(self, still_time: float = 1.0, still_distance: float = 0.05) -> None:
        if not (still_time >= 0.0 and np.isfinite(still_time)):
            raise ValueError(f"StandingTracker still_time = {still_time!r}: expected a number >= 0")
        if not (still_distance > 0.0 and np.isfinite(still_distance)):
            raise ValueError(f"StandingTracker still_distance = {still_distance!r}: expected a positive number")
        self.still_time = float(still_time)
        self.still_distance = float(still_distance)
        self._anchor: np.ndarray | None = None  # [E, N, 2] where each agent last moved
        self._since: np.ndarray | None = None  # [E, N] step at which it got there
        self._seen: np.ndarray | None = None  # [E] step count last seen (-1: new episode)

    def reset(self, envs: np.ndarray) -> None:
        """Forget environments ``envs`` (new episodes)."""
        if self._seen is not None:
            self._seen[np.asarray(envs, dtype=np.int64)] = -1

    def state_dict(self) -> dict[str, np.ndarray]:
        """Anchors, since-steps and last-seen steps as plain arrays (empty before the first update)."""
        if self._anchor is None:
            return {"anchor": np.zeros((0, 0, 2)), "since": np.zeros((0, 0), np.int64), "seen": np.zeros(0, np.int64)}
        return {"anchor": self._anchor.copy(), "since": self._since.copy(), "seen": self._seen.copy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore `state_dict`; a ValueError names what does not fit (nothing changes then)."""
        if not isinstance(state, dict) or set(state) != {"anchor", "since", "seen"}:
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"standing tracker state has keys {got}; expected ['anchor', 'seen', 'since']")
        anchor, since, seen = (np.asarray(state[k]) for k in ("anchor", "since", "seen"))
        if anchor.ndim != 3 or anchor.shape[2] != 2 or since.shape != anchor.shape[:2] or seen.shape != anchor.shape[:1]:
            raise ValueError(f"standing tracker state: anchor {anchor.shape}, since {since.shape} and seen "
                             f"{seen.shape} must be [E, N, 2], [E, N] and [E]")
        if anchor.size == 0:
            self._anchor = self._since = self._seen = None
        else:
            self._anchor = anchor.astype(np.float64)
            self._since, self._seen = since.astype(np.int64), seen.astype(np.int64)

    def update(self, state: WorldState) -> np.ndarray:
        """[E, N] bool: the present agents that have stood still for ``still_time`` (call once per step)."""
        e, n = state.pos.shape[:2]
        step = state.step_count.astype(np.int64)
        if self._anchor is None or self._anchor.shape[0] != e or self._anchor.shape[1] > n:
            self._anchor = state.pos.copy()
            self._since = np.repeat(state.step_count[:, None], n, axis=1).astype(np.int64)
            self._seen = np.full(e, -1, np.int64)
        elif self._anchor.shape[1] < n:
            # the batch grew agent columns (a slot started an episode with more agents): the others'
            # still-times go on; the new columns start now
            old = self._anchor.shape[1]
            self._anchor = np.concatenate([self._anchor, state.pos[:, old:]], axis=1)
            self._since = np.concatenate([self._since, np.repeat(step[:, None], n - old, axis=1)], axis=1)
        fresh = (self._seen < 0) | (step < self._seen)  # a new episode in the slot
        self._anchor[fresh] = state.pos[fresh]
        self._since[fresh] = step[fresh, None]
        gap = state.pos - self._anchor
        moved = np.hypot(gap[..., 0], gap[..., 1]) > self.still_distance
        self._anchor[moved] = state.pos[moved]
        self._since = np.where(moved, step[:, None], self._since)
        self._seen = step.copy()
        still_for = (step[:, None] - self._since) * state.dt[:, None]
        return state.present & (still_for >= self.still_time - 1e-9)
