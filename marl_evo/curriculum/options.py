"""Checks for curriculum options: each raises a ValueError naming the field, the value and what is allowed
(the generic ones are `marl_evo.fields`'s, re-exported here)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.fields import check_choice, check_int, check_number

__all__ = ["check_choice", "check_int", "check_number", "check_steps", "check_variables"]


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
