"""``overlap = true``: the PPO update in a learner process, overlapped with the next rollout's collection."""

from __future__ import annotations

import io

import pytest
import torch

from marl_evo.training import checkpoints, train
from training_helpers import actor_weights, same, tiny, write

SPARSE_SAVES = {"num_steps_per_env": 8, "save_interval": 3}  # checkpoints at 0, 3, 6: updates overlap between


def test_overlapped_runs_are_deterministic_resume_exactly_and_differ_from_the_serial_loop(tmp_path):
    config = write(tmp_path / "ov.toml", tiny(iterations=7, overlap=True, runner=SPARSE_SAVES))
    a = train(config, tmp_path / "a", quiet=True, evaluate=False)
    assert [it for it, _ in checkpoints(a)] == [0, 3, 6]
    serial = train(write(tmp_path / "serial.toml", tiny(iterations=7, runner=SPARSE_SAVES)), tmp_path / "s",
                   quiet=True, evaluate=False)
    assert not same(actor_weights(a), actor_weights(serial))  # the acting weights lag one update
    # stopped after 4 iterations (its last checkpoint waits for the update in flight), then resumed: the
    # same weights as the run straight through (so also the same from one run to the next)
    train(config, tmp_path / "c", iterations=4, quiet=True, evaluate=False)
    out = io.StringIO()
    resumed = train(config, tmp_path / "c", iterations=7, stream=out, evaluate=False)
    assert "resuming at iteration 4" in out.getvalue()
    assert same(actor_weights(a), actor_weights(resumed))
    saved = torch.load(checkpoints(resumed)[-1][1], weights_only=True)
    acting = saved["infos"]["resume"]["overlap"]
    assert set(acting) == {"actor", "critic", "rng"}
    # the checkpoint holds the newest weights; the acting ones are one update behind them
    assert not same(saved["actor_state_dict"], {k: torch.as_tensor(v) for k, v in acting["actor"].items()})


def test_an_overlapped_run_ends_at_its_step_budget_with_the_last_update(tmp_path):
    cfg = tiny(overlap=True, total_steps=3 * 2 * 8, runner=SPARSE_SAVES)
    cfg.pop("iterations")
    run = train(write(tmp_path / "ov.toml", cfg), tmp_path, quiet=True, evaluate=False)
    assert [it for it, _ in checkpoints(run)] == [0, 2]  # the budget's iteration, its update waited for
    first, last = (torch.load(path, weights_only=True)["actor_state_dict"] for _, path in checkpoints(run))
    assert not same(first, last) and same(last, torch.load(run / "policy.pt", weights_only=True)["actor_state_dict"])


def test_overlap_must_be_true_or_false(tmp_path):
    with pytest.raises(ValueError, match=r"overlap = 'yes': expected true or false"):
        train(write(tmp_path / "bad.toml", tiny(overlap="yes")), tmp_path, quiet=True, evaluate=False)
