"""Uniform, fixed-hardest and learnability sampling do what they state (statistical checks, fixed seeds)."""

from __future__ import annotations

import numpy as np
from curriculum_helpers import SyntheticLearner, run
from scipy import stats

from marl_evo.config import DESIGN_VARIABLES, paper_ranges
from marl_evo.curriculum import make_curriculum


def test_uniform_draws_every_variable_uniformly_over_its_range():
    cur = make_curriculum({"name": "uniform"}, seed=7)
    cur.update(0)
    values = [p.config.variables() for p in cur.propose(4000)]
    ranges = paper_ranges()
    for name in DESIGN_VARIABLES:
        x = np.array([v[name] for v in values], dtype=float)
        r = ranges[name]
        if r.levels is not None or r.integer:
            support = list(r.levels) if r.levels is not None else list(range(int(r.easiest), int(r.hardest) + 1))
            counts = [int(np.sum(x == s)) for s in support]
            assert sum(counts) == len(x)
            assert stats.chisquare(counts).pvalue > 1e-3, (name, counts)
        else:
            lo, hi = sorted((r.easiest, r.hardest))
            assert x.min() >= lo and x.max() <= hi
            assert stats.kstest(x, stats.uniform(lo, hi - lo).cdf).pvalue > 1e-3, name
    # independent of each other: no correlation between any two continuous variables
    cont = np.array([[v[n] for n in ("room_size", "corridor_width", "pedestrian_speed")] for v in values])
    corr = np.corrcoef(cont.T)
    assert np.abs(corr[np.triu_indices(3, 1)]).max() < 0.06


def test_fixed_hardest_is_the_hardest_config():
    cur = make_curriculum({"name": "fixed_hardest"}, seed=0)
    rec = cur.update(0)
    assert {p.config for p in cur.propose(10)} == {paper_ranges().hardest()}
    assert all(v == 1.0 for v in rec["levels"].values())


def test_learnability_trains_on_the_top_k_by_p_times_one_minus_p():
    learner = SyntheticLearner({n: 1.0 for n in DESIGN_VARIABLES}, skill0=0.5, slope=8.0, seed=3)
    cur = make_curriculum({"name": "learnability", "refresh_every": 5, "candidates": 30, "scoring_episodes": 6,
                           "top_k": 8, "uniform_fraction": 0.3}, seed=2)
    records = run(cur, learner, 11, envs=20)
    refreshes = [i for i, r in enumerate(records) if r is not None]
    assert refreshes == [0, 5, 10]  # at the first update, then every 5 iterations
    configs, episodes, _, outs = learner.calls[-1]
    assert len(configs) == 30 and episodes == 6
    p = np.array([np.mean([o.success for o in per]) for per in outs])
    score = p * (1 - p)
    expected = sorted(range(30), key=lambda i: (-score[i], i))[:8]
    first_id = cur.next_id - 30
    assert [e["id"] - first_id for e in cur.buffer] == expected
    assert [e["values"] for e in cur.buffer] == [configs[i].variables() for i in expected]
    assert cur.scoring_episodes == 3 * 30 * 6
    assert cur.scoring_steps == sum(o.length for call in learner.calls for per in call[3] for o in per)
    # the mix: 30% uniform draws, the rest uniformly over the buffer
    sources = [pr.source for pr in cur.propose(6000)]
    share = np.mean([s is None for s in sources])
    assert abs(share - 0.3) < 3 * np.sqrt(0.3 * 0.7 / 6000)
    ids = [e["id"] for e in cur.buffer]
    counts = [sum(s == i for s in sources) for i in ids]
    assert sum(counts) == sum(s is not None for s in sources)
    assert stats.chisquare(counts).pvalue > 1e-3
