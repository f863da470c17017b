import numpy as np
import pytest

from marl_evo.rng import STREAMS, counter_uniform, episode_generators, episode_key


def test_episode_generators_are_reproducible_and_independent():
    a = episode_generators(7)
    b = episode_generators(7)
    assert set(a) == set(STREAMS)
    for name in STREAMS:
        assert np.array_equal(a[name].random(5), b[name].random(5))
    c = episode_generators(8)
    assert not np.array_equal(episode_generators(7)["map"].random(5), c["map"].random(5))
    streams = episode_generators(7)
    draws = [streams[n].random(3) for n in STREAMS]
    assert len({tuple(d) for d in draws}) == len(STREAMS)


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True])
def test_bad_seed(bad):
    with pytest.raises(ValueError, match="seed"):
        episode_generators(bad)


def test_counter_uniform_is_pure_and_batch_invariant():
    keys = np.array([episode_key(s) for s in range(8)], dtype=np.uint64)[:, None]
    agents = np.arange(20)[None, :]
    batched = counter_uniform(keys, 5, agents, 0)
    alone = np.stack([counter_uniform(keys[e : e + 1], 5, agents, 0)[0] for e in range(8)])
    assert np.array_equal(batched, alone)
    assert batched.shape == (8, 20)
    assert np.all((batched >= 0) & (batched < 1))
    assert not np.array_equal(counter_uniform(keys, 5, agents, 0), counter_uniform(keys, 6, agents, 0))


def test_counter_uniform_is_roughly_uniform():
    u = counter_uniform(np.uint64(123), np.arange(100_000), 0)
    assert abs(u.mean() - 0.5) < 0.005
    hist, _ = np.histogram(u, bins=10, range=(0, 1))
    assert hist.min() > 9_500 and hist.max() < 10_500
