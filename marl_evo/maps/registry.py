"""Map families registered by name, so configs and files can pick one with a string.

The families (`marl_evo.maps.families`) register themselves when `marl_evo.maps` is imported (which
every import of this module does first). A family's name must be one of
`marl_evo.config.MAP_FAMILIES`, the names a config accepts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from marl_evo.config import MAP_FAMILIES
from marl_evo.registry import Registry

if TYPE_CHECKING:
    from marl_evo.config import EnvConfig
    from marl_evo.maps.base import Map

MapBuilder = Callable[["EnvConfig", np.random.Generator], "Map"]
"""A family builds one map from a config and the generator it must draw from (and nothing else)."""

_FAMILIES: Registry[MapBuilder] = Registry("map family")


def register_map_family(name: str) -> Callable[[MapBuilder], MapBuilder]:
    """Decorator: register a map builder under ``name`` (one of `marl_evo.config.MAP_FAMILIES`)."""
    if name not in MAP_FAMILIES:
        raise ValueError(
            f"map family {name!r} is not in marl_evo.config.MAP_FAMILIES {list(MAP_FAMILIES)}: add it there, "
            "so that configs accept it"
        )

    return _FAMILIES.register(name)


def map_family_names() -> tuple[str, ...]:
    """The registered families' names, in registration order."""
    return _FAMILIES.names()


def get_map_family(name: str) -> MapBuilder:
    return _FAMILIES.get(name)
