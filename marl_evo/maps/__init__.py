"""Static maps: the `Map` type, the registered map families and `generate_map`.

``generate_map(config, seed)`` builds the map of ``config.map_family`` for ``config``, drawing only
from the generator made from ``seed``: the same config and seed always give the same map.
"""

from __future__ import annotations

import numpy as np

import marl_evo.maps.families  # noqa: F401  (registers the built-in families)
from marl_evo.maps.base import Map
from marl_evo.maps.families.common import MapGenerationError
from marl_evo.maps.registry import get_map_family, map_family_names, register_map_family

__all__ = ["Map", "MapGenerationError", "generate_map", "map_family_names", "register_map_family"]


def generate_map(config, seed: int | np.random.Generator) -> Map:
    """The map of ``config.map_family`` for ``config`` and ``seed`` (an int or a numpy Generator)."""
    if isinstance(seed, np.random.Generator):
        rng = seed
    elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        rng = np.random.default_rng(int(seed))
    else:
        raise ValueError(f"generate_map: seed = {seed!r}: expected an int or a numpy Generator")  # noqa: TRY004
    builder = get_map_family(config.map_family)
    try:
        m = builder(config, rng)
    except MapGenerationError as exc:
        raise MapGenerationError(f"{exc} (seed={seed!r})") from None
    if not isinstance(m, Map):
        raise TypeError(f"map family {config.map_family!r} returned {type(m).__name__}, expected a Map")
    return m
