"""Map families registered by name, so configs and files can pick one with a string."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from marl_evo.config import EnvConfig
    from marl_evo.maps.base import Map

MapBuilder = Callable[["EnvConfig", np.random.Generator], "Map"]
"""A family builds one map from a config and the generator it must draw from (and nothing else)."""

_FAMILIES: dict[str, MapBuilder] = {}


def register_map_family(name: str) -> Callable[[MapBuilder], MapBuilder]:
    """Decorator: register a map builder under ``name``."""

    def decorate(builder: MapBuilder) -> MapBuilder:
        if name in _FAMILIES and _FAMILIES[name] is not builder:
            raise ValueError(f"map family {name!r} is already registered")
        _FAMILIES[name] = builder
        return builder

    return decorate


def map_family_names() -> tuple[str, ...]:
    _load_builtin()
    return tuple(_FAMILIES)


def get_map_family(name: str) -> MapBuilder:
    _load_builtin()
    try:
        return _FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown map family {name!r}; expected one of {sorted(_FAMILIES)}") from None


def _load_builtin() -> None:
    import marl_evo.maps.families  # noqa: F401  (registers rooms, empty, forest, campus, irregular)
