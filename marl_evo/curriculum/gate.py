"""The rolling training-PerfScore gate of ECT: a window of episodes and a one-sided confidence bound.

The gate is reached when the window is full and the lower confidence bound of its mean episode
PerfScore, ``mean - z * sd / sqrt(n)`` with z the one-sided normal quantile of ``confidence``, is at
least the gate: a lucky run of episodes does not raise a level, and a mean that only just touches
the gate needs a fuller window than one well above it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from statistics import NormalDist
from typing import Any

import numpy as np

__all__ = ["RollingGate"]


class RollingGate:
    """The last ``window`` episode PerfScores and the test against ``gate``."""

    def __init__(self, gate: float, window: int, confidence: float) -> None:
        self.gate = float(gate)
        self.window = int(window)
        self.confidence = float(confidence)
        self.z = NormalDist().inv_cdf(confidence) if confidence > 0.5 else 0.0
        self.values: list[float] = []

    def add(self, scores: Iterable[float]) -> None:
        self.values.extend(float(s) for s in scores)
        if len(self.values) > self.window:
            del self.values[: len(self.values) - self.window]

    def clear(self) -> None:
        self.values = []

    def summary(self) -> dict[str, Any]:
        """Episodes in the window, their mean and the lower bound (None while empty)."""
        n = len(self.values)
        if n == 0:
            return {"episodes": 0, "mean": None, "lower": None}
        x = np.asarray(self.values)
        mean = float(x.mean())
        sd = float(x.std(ddof=1)) if n > 1 else math.inf
        lower = mean - self.z * sd / math.sqrt(n) if math.isfinite(sd) else -math.inf
        return {"episodes": n, "mean": mean, "lower": float(lower) if math.isfinite(lower) else None}

    def reached(self) -> bool:
        s = self.summary()
        return s["episodes"] >= self.window and s["lower"] is not None and s["lower"] >= self.gate

    def state(self) -> dict[str, Any]:
        return {"values": np.asarray(self.values, dtype=np.float64)}

    def load(self, state: Mapping[str, Any]) -> None:
        self.values = [float(v) for v in np.asarray(state["values"], dtype=np.float64)]
