"""ECT against a synthetic learner: raises at the gate, iterations, the ranking's order, level orders."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

from curriculum_helpers import SyntheticLearner, run

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum import make_curriculum, paper_ranking

REPO = Path(__file__).resolve().parents[2]
ADVANCES = {"raise", "iteration", "next", "done"}


def ect(**options):
    return make_curriculum({"name": "ect", "ranking": "paper", "window": 24, "confidence": 0.9, **options}, seed=3)


def test_ect_follows_the_paper_schedule_in_the_rankings_order():
    cur = ect()
    learner = SyntheticLearner({n: 1.0 for n in DESIGN_VARIABLES}, skill0=0.35, rate=3e-6, seed=1)
    records = run(cur, learner, 900, envs=32)
    order = list(paper_ranking().order)
    last = {n: len(cur.values[n]) - 1 for n in DESIGN_VARIABLES}
    targets, iterations = [], {}
    for prev, rec in pairwise(records):
        advanced = bool(ADVANCES & set(rec["events"]))
        w = rec["window"]
        at_gate = prev["target"] is not None and w["episodes"] >= 24 and w["lower"] is not None and w["lower"] >= 0.75
        assert advanced == at_gate, rec  # a level changes exactly when the window reaches the gate
        t = prev["target"]
        before, after = prev["level_index"], rec["level_index"]
        if rec["event"] == "raise":  # the target one step up, nothing else
            assert after[t] == before[t] + 1
            assert all(after[n] == before[n] for n in DESIGN_VARIABLES if n != t)
        elif rec["event"] in ("iteration", "next", "done"):  # at its hardest: every other variable one step up
            assert before[t] == last[t] and after[t] == last[t]
            assert all(after[n] == min(before[n] + 1, last[n]) for n in DESIGN_VARIABLES if n != t)
            iterations[t] = iterations.get(t, 0) + 1
        if not targets or targets[-1] != rec["target"]:
            targets.append(rec["target"])
    assert [r["target"] for r in records[:1]] == [order[0]]
    assert targets == order + [None]  # every variable in the ranking's order, then done
    assert iterations == {n: 2 for n in order}  # two iterations on each variable
    assert all(cur.level[n] == last[n] for n in DESIGN_VARIABLES)
    assert cur.config() == cur.ranges.hardest()


def test_ect_trains_the_target_with_the_others_easiest_and_ignores_stale_episodes():
    cur = ect()
    cur.update(0)
    first = cur.propose(4)
    values = first[0].config.variables()
    assert values == cur.ranges.easiest().variables()
    assert {p.source for p in first} == {0}
    learner = SyntheticLearner({n: 1.0 for n in DESIGN_VARIABLES}, skill0=5.0, seed=0)  # always succeeds
    cur.observe(learner.train(first * 6))
    cur.update(1)
    assert cur.level[paper_ranking().order[0]] == 1 and cur.stage == 1
    cur.observe(learner.train(first * 6))  # finished after the raise: from stage 0, not counted
    assert cur.gate.summary()["episodes"] == 0


def test_ect_measured_level_order_from_the_shipped_ranking():
    cur = make_curriculum(REPO / "curricula" / "ect.toml", seed=0)
    assert cur.values["room_number"] == (0, 4, 3, 2, 1)  # one room is the hardest map for GA3C-CADRL
    assert cur.values["pedestrian_policy"][0] == 0.8 and cur.values["pedestrian_policy"][-1] == 0.0
    for name in ("room_size", "corridor_width", "convexity", "pedestrian_number", "pedestrian_speed"):
        assert list(cur.values[name]) == cur.ranges[name].steps()  # flat or monotone sweeps keep the file's order
    assert cur.target == "room_number" and cur.queue[0] == "pedestrian_number"


def test_ect_measures_its_ranking_through_the_scorer():
    weights = {"pedestrian_speed": 3.0, "room_size": 2.0, "convexity": 1.0}
    learner = SyntheticLearner(weights, skill0=0.5, slope=6.0, seed=2)
    cur = make_curriculum({"name": "ect", "ranking": "measure", "ranking_episodes": 300}, seed=5)
    rec = cur.update(0, learner.scorer)
    assert rec["events"] == ["ranked"]
    assert rec["ranking"][:3] == ["pedestrian_speed", "room_size", "convexity"]
    assert cur.target == "pedestrian_speed"
    configs, episodes, _, outs = learner.calls[0]
    assert len(configs) == 14 and episodes == 300  # each variable's two ends, the others moderate
    assert cur.scoring_steps == sum(o.length for per in outs for o in per) == rec["scoring_steps"]
    assert cur.scoring_episodes == 14 * 300


def test_ect_reranking_reorders_the_variables_not_yet_trained():
    calls = []

    def ranker(score):
        calls.append(len(score([make_curriculum({"name": "uniform"}).ranges.moderate()], 2)[0]))
        return {n: float(i) for i, n in enumerate(DESIGN_VARIABLES)}  # convexity first, room number last

    cur = make_curriculum({"name": "ect", "ranking": "paper", "rerank_every": 100}, seed=0, ranker=ranker)
    learner = SyntheticLearner({"room_number": 1.0}, seed=0)
    cur.update(0, learner.scorer)
    assert cur.target == "room_number"
    rec = cur.update(150, learner.scorer)
    assert rec["events"] == ["reranked"] and calls == [2]
    assert cur.target == "room_number"  # the current target keeps its iterations
    assert cur.queue == [n for n in reversed(DESIGN_VARIABLES) if n != "room_number"]
    assert cur.scoring_steps > 0


def test_restart_and_steps_options():
    cur = ect(restart=True, steps={"room_number": 3})
    target = cur.target
    assert cur.values[target] == (0, 2, 4)
    learner = SyntheticLearner({n: 1.0 for n in DESIGN_VARIABLES}, skill0=5.0, seed=0)  # always succeeds
    events = [r["event"] for r in run(cur, learner, 4, envs=24)]
    assert events == [None, "raise", "raise", "iteration", "raise"]
    assert cur.target == target and cur.iteration == 1 and cur.level[target] == 1  # the second iteration restarted
    assert all(cur.level[n] == 1 for n in DESIGN_VARIABLES if n != target)
