"""Strict JSON for every report and log the project writes: one sanitiser and its inverse.

Strict JSON has no infinity and no NaN, and ``json`` cannot write numpy values. `json_safe` turns a
value into plain JSON data: numpy arrays into lists, numpy scalars into Python numbers, tuples into
lists, mapping keys into strings, an infinite float into the string ``"inf"`` or ``"-inf"`` (an
infinite convexity, a clearance with nothing to keep clear of) and NaN into None. `json_restore`
turns the two strings back into floats; None stays None (a NaN is not told apart from a missing value).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["INF", "NEG_INF", "json_restore", "json_safe"]

INF = "inf"
NEG_INF = "-inf"


def json_safe(x: Any) -> Any:
    """``x`` as plain, strict JSON data (see the module docstring)."""
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        if math.isinf(x):
            return INF if x > 0 else NEG_INF
        return None if math.isnan(x) else x
    if isinstance(x, Mapping):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x


def json_restore(x: Any) -> Any:
    """The inverse of `json_safe` for infinities: ``"inf"`` and ``"-inf"`` back to floats, anywhere in ``x``."""
    if isinstance(x, str):
        return math.inf if x == INF else -math.inf if x == NEG_INF else x
    if isinstance(x, Mapping):
        return {k: json_restore(v) for k, v in x.items()}
    if isinstance(x, list):
        return [json_restore(v) for v in x]
    return x
