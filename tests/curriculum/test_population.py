"""The population against a synthetic learner: fitness rises, members follow the learner's frontier,
and mutation follows the ranking (measured over many mutations)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from curriculum_helpers import SyntheticLearner, run

from marl_evo.config import DESIGN_VARIABLES, paper_ranges
from marl_evo.curriculum import Ranking, make_curriculum, paper_ranking
from marl_evo.curriculum.mutation import Genomes, MutationParams, mutate


def population(**options):
    base = {"name": "population", "ranking": "paper", "size": 12, "generation_every": 2, "rerank_every": 0}
    return make_curriculum({**base, **options}, seed=11)


def test_population_fitness_rises_and_members_move_to_the_frontier():
    weights = dict(paper_ranking().differences)
    learner = SyntheticLearner(weights, skill0=0.15, rate=1.2e-6, slope=10.0, seed=4)
    cur = population()
    records = [r for r in run(cur, learner, 240, envs=48) if r is not None]
    gens = [r for r in records if r["event"] == "generation"]
    assert len(gens) == 120
    fitness = [g["fitness"]["mean"] for g in gens]
    assert np.mean(fitness[-20:]) > np.mean(fitness[:5]) + 0.2
    # the members' difficulty for the learner against its frontier (PerfScore = gate) at that time
    config_of = cur.config_of
    gaps = []
    for g in gens:
        d = [learner.difficulty(config_of(m["values"])) for m in g["population"]]
        gaps.append(np.mean(d))
    start, end = np.mean(gaps[:3]), np.mean(gaps[-10:])
    assert end > start + 0.3  # the population moved towards harder configs as the learner improved
    assert abs(end - learner.frontier(0.75)) < 0.12  # and sits near the learner's frontier
    mean_ps = np.mean([e["perfscore"] for g in gens[-10:] for e in g["scored"]])
    assert abs(mean_ps - 0.75) < 0.25  # members are scored near the gate, not solved or impossible
    spread = gens[-1]["spread"]["room_number"]
    assert spread[4] > spread[0]  # still spread


def test_members_with_few_episodes_get_scoring_episodes():
    learner = SyntheticLearner({"room_number": 1.0}, seed=0)
    cur = population(min_episodes=50, scoring_episodes=6)
    run(cur, learner, 2, envs=16)  # 32 training episodes over 12 members: everybody is short
    (configs, episodes, _, outs), = learner.calls
    assert len(configs) == 12 and episodes == 6
    assert cur.scoring_episodes == 72 and cur.scoring_steps == sum(o.length for per in outs for o in per)
    assert all(e["scoring_episodes"] == 6 for e in cur.archive)
    assert len(cur.archive) == 12 and sorted(e["id"] for e in cur.archive) == list(range(12))


def test_uniform_fraction_of_slots():
    cur = population(uniform_fraction=0.2)
    cur.update(0)
    sources = [p.source for p in cur.propose(5000)]
    share = sum(s is None for s in sources) / len(sources)
    assert abs(share - 0.2) < 3 * np.sqrt(0.2 * 0.8 / 5000)
    assert {s for s in sources if s is not None} == set(cur.ids.tolist())


def test_mutation_follows_the_ranking():
    ranges = paper_ranges()
    genomes = Genomes(ranges)
    # distinct weights; pedestrian_speed helps the learner at its listed hard end (negative difference)
    diffs = {"pedestrian_number": 0.7, "room_size": 0.5, "pedestrian_speed": -0.35, "corridor_width": 0.2,
             "pedestrian_policy": 0.12, "room_number": 0.06, "convexity": 0.03}
    ranking = Ranking(tuple(diffs.items()))
    rng = np.random.default_rng(0)
    start = genomes.snap(np.full(len(DESIGN_VARIABLES), 0.5))
    n = 20000
    children = np.array([mutate(rng, start, ranking, genomes, MutationParams()) for _ in range(n)])
    delta = children - start
    idx = {name: DESIGN_VARIABLES.index(name) for name in DESIGN_VARIABLES}
    changed = {name: float(np.mean(delta[:, idx[name]] != 0)) for name in DESIGN_VARIABLES}
    order = list(ranking.order)
    floor = 0.1 * 0.7
    above = [name for name in order if abs(diffs[name]) > floor]  # the floored ones share one weight
    freqs = [changed[name] for name in above]
    assert all(a > b for a, b in pairwise(freqs)), changed  # more hurtful: mutated more often
    floored = [changed[name] for name in order if abs(diffs[name]) <= floor]
    assert max(floored) - min(floored) < 0.02 and max(floored) < freqs[-1]
    # step sizes grow with the weight (continuous variables)
    continuous = [name for name in above if genomes.grid[idx[name]] == 0]
    sizes = [np.mean(np.abs(delta[delta[:, idx[name]] != 0, idx[name]])) for name in continuous]
    assert all(a > b for a, b in pairwise(sizes)), dict(zip(continuous, sizes))
    # directions: towards the end that hurts, more so for the more hurtful
    toward = {}
    for name in above:
        moved = delta[:, idx[name]][delta[:, idx[name]] != 0]
        hurt = np.sign(diffs[name])
        toward[name] = float(np.mean(np.sign(moved) == hurt))
    assert all(v > 0.5 for v in toward.values()), toward
    assert toward["pedestrian_number"] > toward["corridor_width"] + 0.05
    assert np.mean(delta[:, idx["pedestrian_speed"]][delta[:, idx["pedestrian_speed"]] != 0] < 0) > 0.55
    assert (delta != 0).any(axis=1).mean() > 0.995  # children differ from their parents (a reflection may land back)


def test_discrete_genes_stay_on_their_grid():
    genomes = Genomes(paper_ranges())
    rng = np.random.default_rng(1)
    g = genomes.uniform(rng)
    for _ in range(500):
        g = mutate(rng, g, paper_ranking(), genomes)
        values = genomes.values(g)
        assert isinstance(values["room_number"], int) and 0 <= values["room_number"] <= 4
        assert isinstance(values["pedestrian_number"], int) and 10 <= values["pedestrian_number"] <= 18
        assert values["convexity"] in (1, 2, 3, 4, float("inf"))
        assert 0.5 <= values["room_size"] <= 1.0
