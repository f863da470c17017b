"""Kept ceilings: every episode's answer stored once per (config, seed), so a rerun is instant.

One JSON-lines file per (config, map choice, resolution, refinement, oracle version) in a cache
folder (``$MARL_EVO_CACHE/ceiling``, else ``~/.cache/marl-evo/ceiling``); each line is one episode's
`EpisodeCeiling`. A line cut short by a crash is ignored and that episode is solved again.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_evo.config import EnvConfig
from marl_evo.oracle.ceiling import (
    DEFAULT_REFINE,
    DEFAULT_RESOLUTION,
    ORACLE_VERSION,
    EpisodeCeiling,
    episode_ceilings,
)


def default_cache_dir() -> Path:
    root = os.environ.get("MARL_EVO_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "marl-evo") / "ceiling"


def _key(config: EnvConfig, map_pool: int | None, maps: tuple[int, int] | None, resolution: float,
         refine: int, pedestrians: str | None) -> str:
    blob = json.dumps({"config": config.replace(end_on_collision=False).to_dict(), "map_pool": map_pool,
                       "pedestrians": pedestrians,
                       "maps": maps, "resolution": resolution, "refine": refine, "version": ORACLE_VERSION},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _read(path: Path) -> dict[int, EpisodeCeiling]:
    kept: dict[int, EpisodeCeiling] = {}
    if not path.is_file():
        return kept
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            c = EpisodeCeiling.from_dict(json.loads(line))
        except (ValueError, TypeError):
            continue  # a line cut short by a crash
        kept[c.seed] = c
    return kept


def kept_ceilings(
    config: EnvConfig,
    seeds: Sequence[int],
    *,
    map_pool: int | None = None,
    maps: int | None = None,
    pedestrian_controller: str | None = None,
    resolution: float = DEFAULT_RESOLUTION,
    refine: int = DEFAULT_REFINE,
    cache_dir: str | Path | None = None,
    progress: Any = None,
) -> list[EpisodeCeiling]:
    """`episode_ceilings` for ``seeds`` (episode k on map k mod ``maps`` when given), reading the
    episodes already kept and keeping each new one as soon as it is solved."""
    if maps is not None and map_pool is not None:
        raise ValueError("give maps (episode k on map k mod M) or map_pool (random draws), not both")
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    seeds = [int(s) for s in seeds]
    first = seeds[0] if seeds else 0  # with maps, episode k = seed - first runs on map k mod maps
    key = _key(config, map_pool, None if maps is None else (maps, first), resolution, refine, pedestrian_controller)
    path = folder / f"{key}.jsonl"
    kept = _read(path)
    if progress is not None:
        progress.update(sum(s in kept for s in seeds))
    todo = [s for s in seeds if s not in kept]
    if todo:
        with path.open("a", encoding="utf-8") as fh:
            for i in range(0, len(todo), 16):
                chunk = todo[i : i + 16]
                indices = None if maps is None else [(s - first) % maps for s in chunk]
                for c in episode_ceilings(config, chunk, map_pool=map_pool, map_indices=indices,
                                          pedestrian_controller=pedestrian_controller,
                                          resolution=resolution, refine=refine):
                    kept[c.seed] = c
                    fh.write(json.dumps(c.to_dict()) + "\n")
                    fh.flush()
                    if progress is not None:
                        progress.update(1)
    return [kept[s] for s in seeds]
