"""Checks for curriculum options: each raises a ValueError naming the field, the value and what is allowed."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from marl_evo.config import DESIGN_VARIABLES

__all__ = ["check_choice", "check_int", "check_number", "check_steps", "check_variables"]


def check_int(owner: str, name: str, value: Any, low: int, high: int | None = None) -> int:
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        raise ValueError(f"{owner}.{name} = {value!r}: expected {allowed}")
    return int(value)


def check_number(owner: str, name: str, value: Any, low: float, high: float, *,
                 low_open: bool = False, high_open: bool = False) -> float:
    """A finite number in the interval (ends open or closed; an infinite end means unbounded)."""
    left, right = "(" if low_open or math.isinf(low) else "[", ")" if high_open or math.isinf(high) else "]"
    allowed = f"a number in {left}{low:g}, {high:g}{right}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{owner}.{name} = {value!r}: expected {allowed}")
    below = value <= low if low_open else value < low
    above = value >= high if high_open else value > high
    if below or above:
        raise ValueError(f"{owner}.{name} = {value!r}: expected {allowed}")
    return float(value)


def check_choice(owner: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{owner}.{name} = {value!r}: expected one of {list(choices)}")
    return str(value)


def check_variables(owner: str, name: str, names: Any) -> tuple[str, ...]:
    """Design-variable names (each one of the ranges file's seven)."""
    if isinstance(names, str) or not isinstance(names, (list, tuple)):
        raise ValueError(f"{owner}.{name} = {names!r}: expected a list of design variables")  # noqa: TRY004
    bad = [n for n in names if n not in DESIGN_VARIABLES]
    if bad:
        raise ValueError(f"{owner}.{name}: variable(s) {bad} are not in the ranges file; expected some of "
                         f"{list(DESIGN_VARIABLES)}")
    return tuple(names)


def check_steps(owner: str, value: Any) -> tuple[tuple[str, int], ...]:
    """``steps = {variable = n, ...}``: curriculum steps per variable (n >= 2), as sorted pairs."""
    if isinstance(value, (tuple, list)):  # already checked pairs (a dataclass rebuilt from itself)
        value = dict(value)
    if not isinstance(value, Mapping):
        raise ValueError(f"{owner}.steps = {value!r}: expected a table {{variable = number of steps}}")  # noqa: TRY004
    check_variables(owner, "steps", list(value))
    return tuple(sorted((k, check_int(owner, f"steps.{k}", v, 2, 1000)) for k, v in value.items()))
