"""Seeding: one root seed flows to every generator; no global random state anywhere.

Two kinds of randomness are used. Episode set-up (maps, pedestrian layouts, start and goal) draws from
numpy Generators spawned from one `SeedSequence` per episode seed. Randomness inside the batched step
(random-walk waypoints, speeds) is counter based: a pure hash of (episode key, step, agent, slot), so
that an environment's episode is the same bit for bit whether it runs alone or batched with others.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

STREAMS: tuple[str, ...] = ("map", "pedestrians", "robot", "controllers")
"""The named child streams of an episode seed, in spawn order (never reorder: it changes episodes)."""


class EpisodeStreams(Mapping[str, np.random.Generator]):
    """The child generators of one episode seed by name, each made on first use (making a generator
    costs tens of microseconds, and most callers need only some of the streams)."""

    def __init__(self, seq: np.random.SeedSequence) -> None:
        self._children = dict(zip(STREAMS, seq.spawn(len(STREAMS))))
        self._made: dict[str, np.random.Generator] = {}

    def __getitem__(self, name: str) -> np.random.Generator:
        gen = self._made.get(name)
        if gen is None:
            gen = self._made[name] = np.random.default_rng(self._children[name])
        return gen

    def __iter__(self) -> Iterator[str]:
        return iter(STREAMS)

    def __len__(self) -> int:
        return len(STREAMS)


def episode_generators(seed: int | np.random.SeedSequence) -> EpisodeStreams:
    """Child generators for one episode, one per name in `STREAMS`."""
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(_check_seed(seed))
    return EpisodeStreams(seq)


def episode_key(seed: int | np.random.SeedSequence) -> np.uint64:
    """A 64-bit key for the counter-based stream of one episode."""
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(_check_seed(seed))
    return np.uint64(seq.generate_state(2, np.uint64)[1])


def _check_seed(seed: object) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r}: expected a non-negative integer")
    return int(seed)


_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser: a bijective avalanche on uint64."""
    x = x ^ (x >> np.uint64(30))
    x = x * _M1
    x = x ^ (x >> np.uint64(27))
    x = x * _M2
    return x ^ (x >> np.uint64(31))


def counter_uniform(key: np.ndarray, *counters: np.ndarray | int) -> np.ndarray:
    """Uniform floats in [0, 1) that depend only on ``key`` and the counters (broadcast together).

    ``key`` is typically [E, 1] (one key per environment); counters are the step, the agent index and
    a slot number for several draws at one step.
    """
    with np.errstate(over="ignore"):
        x = np.asarray(key, dtype=np.uint64)
        for c in counters:
            x = _mix(x ^ (np.asarray(c, dtype=np.uint64) * _GOLDEN + _GOLDEN))
        x = _mix(x)
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)
