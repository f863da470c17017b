"""Drawing the scenarios of future episodes ahead of time, in a worker process.

A scenario is a pure function of (config, seed, pedestrian controller, map pool), so where it is drawn
changes nothing: a learner that knows its next episode seeds (`marl_evo.vec_env.CrowdVecEnv` draws
them in blocks) hands them to a `ScenarioPrefetcher`, whose worker builds them on the other core while
the simulation steps. Under one config (`schedule`) maps travel as their pool index and are taken from
the local map cache, so only the agents cross the process boundary; under a curriculum's configs
(`schedule_pairs`: each (config, seed) pair of the episodes to come, most configs seen once) the map
travels too (a small pickle; the map is what costs most to draw). A scenario that is not ready when it
is needed, or whose agents cannot be placed (`PlacementError`: the learner redraws it), is built locally
(never waited for): the prefetcher can make a run faster, never different. A ``prepare`` function (of a
higher layer: the navigator's first plan of the robot) runs on each scenario in the worker too, and its
result comes back with the scenario (`take_prepared`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any

from marl_evo.config import EnvConfig
from marl_evo.executors import process_pool
from marl_evo.maps.base import Map
from marl_evo.world.placement import PlacementError
from marl_evo.world.scenario import Scenario, build_scenario, cached_map

CHUNK = 32
"""Scenarios built per worker task (fewer, larger messages between the processes)."""

MAPS_KEPT = 256
"""Maps that came with scheduled pairs kept per (config, pool index), so a config seen again reuses one
map object (and the caches it has built) as the local map cache would."""

_Transport = tuple  # (seed, agents, key, map_index, map or None, prepared): a scenario without its config


def build_for_transport(config: EnvConfig, seeds: Sequence[int], pedestrian_controller: str | None,
                        map_pool: int, prepare: Callable[[Scenario], Any] | None = None) -> list[_Transport]:
    """The scenarios of ``seeds``, without their config and map (run in the worker)."""
    return build_pairs_for_transport([(config, s) for s in seeds], pedestrian_controller, map_pool, prepare,
                                     ship_maps=False)


def build_pairs_for_transport(pairs: Sequence[tuple[EnvConfig, int]], pedestrian_controller: str | None,
                              map_pool: int, prepare: Callable[[Scenario], Any] | None = None,
                              ship_maps: bool = True) -> list[_Transport | None]:
    """The scenarios of (config, seed) ``pairs``, without their config, with their map if ``ship_maps``
    and ``prepare``'s result; None for a pair whose agents cannot be placed (run in the worker)."""
    out: list[_Transport | None] = []
    for config, seed in pairs:
        try:
            s = build_scenario(config, int(seed), pedestrian_controller=pedestrian_controller, map_pool=map_pool)
        except PlacementError:
            out.append(None)
            continue
        out.append((s.seed, s.agents, s.key, s.map_index, s.map if ship_maps else None,
                    prepare(s) if prepare is not None else None))
    return out


class ScenarioPrefetcher:
    """Builds the scenarios of scheduled seeds in one worker process; `take` collects them.

    Args:
        pedestrian_controller: as for `build_scenario`.
        map_pool: the number of cached maps per config (a pool is required: maps are not shipped).
        ahead: at most this many scheduled scenarios are kept (older unclaimed ones are dropped).
        prepare: run on each scenario in the worker; its result comes with the scenario
            (`take_prepared`). A picklable function (module level, or a ``functools.partial`` of one).
    """

    def __init__(self, pedestrian_controller: str | None, map_pool: int, ahead: int = 1024,
                 prepare: Callable[[Scenario], Any] | None = None) -> None:
        if not map_pool:
            raise ValueError("ScenarioPrefetcher needs a map pool (maps are taken from the local cache)")

        self.pedestrian_controller = pedestrian_controller
        self.map_pool = int(map_pool)
        self.prepare = prepare
        self.ahead = int(ahead)
        self._pool = process_pool(1)
        self._pending: list[tuple[list[EnvConfig], int, Future]] = []  # each pair's config, last position, task
        self._position: dict[int, int] = {}  # seed -> its place in the scheduled order
        self._scheduled = 0
        self._ready: dict[tuple[EnvConfig, int], _Transport] = {}
        self._maps: dict[tuple[EnvConfig, int], Map] = {}
        self.hits = 0
        self.misses = 0

    def schedule(self, config: EnvConfig, seeds: Sequence[int]) -> None:
        """Start building the scenarios of ``seeds`` (in this order) under ``config``."""
        seeds = [int(s) for s in seeds]
        for start in range(0, len(seeds), CHUNK):
            chunk = seeds[start : start + CHUNK]
            self._submit([config] * len(chunk), chunk, build_for_transport, config, chunk)

    def schedule_pairs(self, pairs: Sequence[tuple[EnvConfig, int]]) -> None:
        """Start building the scenarios of (config, seed) ``pairs`` (in this order), their maps shipped."""
        pairs = [(c, int(s)) for c, s in pairs]
        for start in range(0, len(pairs), CHUNK):
            chunk = pairs[start : start + CHUNK]
            self._submit([c for c, _ in chunk], [s for _, s in chunk], build_pairs_for_transport, chunk)

    def _submit(self, configs: list[EnvConfig], seeds: list[int], fn, *args) -> None:
        try:
            future = self._pool.submit(fn, *args, self.pedestrian_controller, self.map_pool, self.prepare)
        except Exception:  # noqa: BLE001 - a broken worker only means these scenarios are built locally
            return
        for seed in seeds:
            self._position[seed] = self._scheduled
            self._scheduled += 1
        self._pending.append((configs, self._position[seeds[-1]], future))

    def take(self, config: EnvConfig, seed: int) -> Scenario | None:
        """The scenario of (config, seed) if the worker has built it, else None (build it yourself)."""
        return self.take_prepared(config, seed)[0]

    def take_prepared(self, config: EnvConfig, seed: int) -> tuple[Scenario | None, Any]:
        """(`take`'s scenario, what ``prepare`` gave for it) or (None, None)."""
        self._collect()
        item = self._ready.pop((config, int(seed)), None)
        position = self._position.pop(int(seed), None)
        if item is None:
            self.misses += 1
            if position is not None:  # the worker is behind: drop its queued work that is already passed
                self._pending = [p for p in self._pending if p[1] > position or not p[2].cancel()]
            return None, None
        self.hits += 1
        seed_, agents, key, map_index, shipped, prepared = item
        if shipped is None:
            world = cached_map(config, map_index)
        else:
            world = self._maps.setdefault((config, map_index), shipped)
            while len(self._maps) > MAPS_KEPT:
                self._maps.pop(next(iter(self._maps)))
        return Scenario(config, seed_, world, agents, key, map_index), prepared

    def _collect(self) -> None:
        still = []
        for configs, last, future in self._pending:
            if not future.done():
                still.append((configs, last, future))
                continue
            try:
                items = future.result()
            except Exception:  # noqa: BLE001 - a lost chunk only means those scenarios are built locally
                continue
            for config, item in zip(configs, items):
                if item is not None:  # None: its agents could not be placed (the learner redraws it)
                    self._ready[(config, item[0])] = item
        self._pending = still
        while len(self._ready) > self.ahead:  # drop the oldest unclaimed (e.g. after a state restore)
            self._ready.pop(next(iter(self._ready)))
        while len(self._position) > 4 * self.ahead:
            self._position.pop(next(iter(self._position)))

    def wait(self, timeout: float | None = None) -> None:
        """Block until the worker has built everything scheduled so far (for benchmarks and tests)."""
        for _, _, future in list(self._pending):
            future.result(timeout=timeout)

    def close(self) -> None:
        """Stop the worker (pending work is dropped)."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pending = []
        self._ready = {}
        self._position = {}
        self._maps = {}

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass
