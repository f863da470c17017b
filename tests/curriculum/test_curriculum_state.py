"""state_dict round trips mid-run: a restored curriculum continues bit for bit, for every curriculum."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
from curriculum_helpers import SyntheticLearner, run, same

from marl_evo.config import DESIGN_VARIABLES
from marl_evo.curriculum import check_plain, load_curriculum, make_curriculum

REPO = Path(__file__).resolve().parents[2]
SMALL = {
    "uniform": {},
    "fixed_hardest": {},
    "ect": {"window": 20},
    "population": {"size": 6, "generation_every": 3, "rerank_every": 2, "ranking_episodes": 4},
    "learnability": {"refresh_every": 4, "candidates": 10, "top_k": 3},
}


def through_a_checkpoint(state):
    """The state as training checkpoints store it: plain form, torch.save, torch.load(weights_only=True)."""
    import io

    import torch

    from marl_evo.training.state import from_plain, to_plain

    buffer = io.BytesIO()
    torch.save({"curriculum": to_plain(copy.deepcopy(state))}, buffer)
    buffer.seek(0)
    return from_plain(torch.load(buffer, weights_only=True)["curriculum"])


@pytest.mark.parametrize("name", sorted(SMALL))
def test_round_trip_mid_run_continues_identically(name):
    shipped = load_curriculum(REPO / "curricula" / f"{name}.toml")
    options = {**{k: v for k, v in vars(shipped.options).items()}, **SMALL[name]}
    config = {"name": name, **options}
    learner = SyntheticLearner({n: 1.0 for n in DESIGN_VARIABLES}, skill0=0.45, rate=4e-6, seed=9)
    cur = make_curriculum(config, seed=21)
    run(cur, learner, 13, envs=24)
    cur.observe(learner.train(cur.propose(5)))  # mid-iteration: episodes seen, no update yet
    state = cur.state_dict()
    check_plain(state)
    saved = through_a_checkpoint(state)
    twin_learner = learner.snapshot()

    later = run(cur, learner, 17, envs=24, first=False)
    resumed = make_curriculum(config, seed=999)  # the seed comes back from the state
    resumed.load_state_dict(saved)
    again = run(resumed, twin_learner, 17, envs=24, first=False)
    assert same(later, again)
    assert same(cur.state_dict(), resumed.state_dict())
    assert resumed.scoring_steps == cur.scoring_steps and resumed.records == cur.records
    if name in ("population", "learnability"):
        assert cur.scoring_steps > 0


def test_state_from_other_options_is_refused():
    a = make_curriculum({"name": "ect", "ranking": "paper", "gate": 0.5}, seed=0)
    b = make_curriculum({"name": "ect", "ranking": "paper", "gate": 0.6}, seed=0)
    with pytest.raises(ValueError, match="other options"):
        b.load_state_dict(a.state_dict())
    with pytest.raises(ValueError, match="'uniform'"):
        make_curriculum({"name": "uniform"}).load_state_dict(a.state_dict())
