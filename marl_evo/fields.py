"""Field checks for TOML-loaded configs: each returns the checked value or raises a ValueError that names
where the field is, its name, the value and what is allowed (one line, for the command line to print).

``where`` is the file or table (e.g. ``"policies/x.toml"`` or ``"ECTOptions"``) and ``sep`` what joins it
to the field name: ``"."`` for an option of a table (``ECTOptions.gate = 2``), ``": "`` for a key of a
file (``policies/x.toml: iterations = 0``). One set of checks for the environment config, the training
config, the curriculum options, the study config and the suites.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["check_choice", "check_int", "check_keys", "check_number"]


def _not_a_number(value: Any) -> str:
    """The end of a message for a value of the wrong type ("" for a number of the right type)."""
    return f", got {type(value).__name__}" if isinstance(value, bool) or not isinstance(value, (int, float)) else ""


def check_int(where: str, name: str, value: Any, low: int, high: int | None = None, *, sep: str = ".",
              whole_floats: bool = False) -> int:
    """An integer in [low, high] (no upper bound when ``high`` is None); booleans are refused, and floats
    unless ``whole_floats`` (then a whole float such as 3.0 is taken as 3)."""
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
    whole = (whole_floats and isinstance(value, float) and math.isfinite(value) and value.is_integer())
    if (isinstance(value, bool) or not (isinstance(value, int) or whole) or value < low
            or (high is not None and value > high)):
        raise ValueError(f"{where}{sep}{name} = {value!r}: expected {allowed}{_not_a_number(value)}")
    return int(value)


def check_number(where: str, name: str, value: Any, low: float, high: float, *, low_open: bool = False,
                 high_open: bool = False, allow_inf: bool = False, sep: str = ".") -> float:
    """A finite number in the interval (ends open or closed; an infinite end means unbounded), or +inf
    with ``allow_inf``."""
    left, right = "(" if low_open or math.isinf(low) else "[", ")" if high_open or math.isinf(high) else "]"
    allowed = f"a number in {left}{low:g}, {high:g}{right}" + (" or inf" if allow_inf else "")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ValueError(f"{where}{sep}{name} = {value!r}: expected {allowed}{_not_a_number(value)}")
    if allow_inf and value == math.inf:
        return math.inf
    below = value <= low if low_open else value < low
    above = value >= high if high_open else value > high
    if not math.isfinite(value) or below or above:
        raise ValueError(f"{where}{sep}{name} = {value!r}: expected {allowed}")
    return float(value)


def check_choice(where: str, name: str, value: Any, choices: tuple[str, ...], *, sep: str = ".") -> str:
    """One of ``choices``."""
    if value not in choices:
        raise ValueError(f"{where}{sep}{name} = {value!r}: expected one of {list(choices)}")
    return str(value)


def check_keys(where: str, data: Any, allowed: Iterable[str], table: str | None = None) -> None:
    """``data`` is a table whose keys are all ``allowed``; ``table`` names it in the message
    (``where: [table] has unknown key(s) ...``)."""
    allowed = sorted(allowed)
    label = f"[{table}] " if table is not None else ""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: {label}must be a table, got {type(data).__name__}")  # noqa: TRY004
    unknown = [k for k in data if k not in allowed]
    if unknown and table is not None:
        raise ValueError(f"{where}: {label}has unknown key(s) {unknown}; allowed keys: {allowed}")
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {allowed}")
