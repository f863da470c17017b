"""Checkpoints: plain-data resume state, refusal of checkpoints that could run code, extra state objects."""

from __future__ import annotations

import contextlib
import io
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from training_helpers import tiny, write

from marl_evo.training import (
    CheckpointError,
    StateError,
    build_env,
    checkpoints,
    export_policy,
    policy_meta,
    resolve_training_config,
    runner_class,
    train,
    train_cfg,
)


def runs_code(marker: Path) -> object:
    """An object whose unpickling writes ``marker`` (what a hostile run folder would hold)."""

    class RunsCode:
        def __reduce__(self):
            return (exec, (f"open({str(marker)!r}, 'w').close()",))

    return RunsCode()


def test_the_payload_runs_when_unpickled(tmp_path):
    """The control: the crafted payload of the tests below does run code under pickle."""
    pickle.loads(pickle.dumps(runs_code(tmp_path / "control")))
    assert (tmp_path / "control").exists()


@pytest.fixture
def run(tmp_path) -> tuple[Path, Path]:
    """A finished two-iteration run (its config, its folder)."""
    config = write(tmp_path / "tiny.toml", tiny(iterations=2, prefetch=False))
    return config, train(config, tmp_path / "runs", quiet=True, evaluate=False)


def test_checkpoint_state_is_plain_data(run):
    _config, run_dir = run
    data = torch.load(checkpoints(run_dir)[-1][1], weights_only=True)
    infos = data["infos"]
    assert sorted(infos) == ["policy", "resume", "resume_format"]
    assert sorted(infos["resume"]) == ["env", "torch_rng"]
    env = infos["resume"]["env"]
    assert env["world"]["pos"]["dtype"] == "float64" and env["world"]["pos"]["data"].dtype == torch.float64
    assert env["world"]["key"]["dtype"] == "uint64"
    assert set(env["seed_rng"]["state"]["state"]) == {"__plain__", "value"}  # the 128-bit PCG64 state, as text


@pytest.mark.parametrize("where", ["resume", "old_format"])
def test_a_checkpoint_that_would_run_code_is_refused(run, tmp_path, where):
    config, run_dir = run
    marker = tmp_path / "payload_ran"
    newest = checkpoints(run_dir)[-1][1]
    data = torch.load(newest, weights_only=True)
    if where == "resume":  # a pickled object inside the new layout
        data["infos"]["resume"]["env"]["world"] = runs_code(marker)
        pattern = r"model_1\.pt: refused: it holds objects other than tensors and plain data.*could run code"
    else:  # the older layout: the environment state as a uint8 tensor of pickled bytes
        payload = pickle.dumps({"world": runs_code(marker)})
        data["infos"] = {
            "policy": data["infos"]["policy"],
            "torch_rng": torch.get_rng_state(),
            "env_state": torch.frombuffer(bytearray(payload), dtype=torch.uint8),
        }
        pattern = r"model_1\.pt: its environment state is pickled bytes.*not unpickled"
    torch.save(data, newest)
    with pytest.raises(CheckpointError, match=pattern):
        train(config, tmp_path / "runs", iterations=3, quiet=True, evaluate=False)
    assert not marker.exists()
    assert [it for it, _ in checkpoints(run_dir)] == [0, 1]  # refused, not skipped for model_0
    if where == "resume":
        with pytest.raises(CheckpointError, match="could run code"):
            export_policy(run_dir)
        assert not marker.exists()


class Counter:
    """A stand-in for a curriculum: a random stream, a count, an array history."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.count = 0
        self.history = np.zeros(0)

    def advance(self) -> None:
        self.count += 1
        self.history = np.append(self.history, self.rng.random())

    def state_dict(self) -> dict:
        return {"rng": self.rng, "count": self.count, "history": self.history}

    def load_state_dict(self, state: dict) -> None:
        self.rng, self.count, self.history = state["rng"], state["count"], state["history"]


def make_runner(tmp_path, **extra):
    resolved = resolve_training_config(tiny(prefetch=False), tmp_path)
    env = build_env(resolved)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = runner_class()(env, train_cfg(resolved), log_dir=None, device="cpu")
    runner.policy = policy_meta(resolved, env)
    for name, obj in extra.items():
        runner.add_state(name, obj)
    return runner


def test_extra_state_objects_are_saved_and_restored(tmp_path):
    counter = Counter(3)
    runner = make_runner(tmp_path, curriculum=counter)
    for _ in range(4):
        counter.advance()
    runner.current_learning_iteration = 0
    runner.save(str(tmp_path / "model_0.pt"))
    counter.advance()  # what the uninterrupted run does next

    restored = Counter(99)
    other = make_runner(tmp_path, curriculum=restored)
    other.load(str(tmp_path / "model_0.pt"))
    assert restored.count == 4 and restored.history.tolist() == counter.history[:4].tolist()
    restored.advance()
    assert restored.history.tolist() == counter.history.tolist()  # the random stream continues exactly

    with pytest.raises(CheckpointError, match=r"saved state for \['curriculum', 'env', 'torch_rng'\]; "
                                              r"this run resumes \['env', 'torch_rng'\]"):
        make_runner(tmp_path).load(str(tmp_path / "model_0.pt"))


def test_add_state_errors(tmp_path):
    runner = make_runner(tmp_path)
    with pytest.raises(ValueError, match="'env' is taken"):
        runner.add_state("env", Counter(1))
    with pytest.raises(ValueError, match="expected an identifier"):
        runner.add_state("a.b", Counter(1))
    with pytest.raises(TypeError, match="has no state_dict"):
        runner.add_state("curriculum", object())
    bad = Counter(1)
    bad.history = [object()]
    runner.add_state("curriculum", bad)
    with pytest.raises(StateError, match=r"resume\.curriculum\.history\[0\]: cannot store a builtins\.object"):
        runner.save(str(tmp_path / "model_0.pt"))
    assert not (tmp_path / "model_0.pt").exists()


def test_export_policy_from_a_chosen_checkpoint(tmp_path):
    from marl_evo.training import train

    run = train(tiny(iterations=3), tmp_path, name="run", quiet=True, evaluate=False)
    out = export_policy(run, iteration=1, out=tmp_path / "chosen.pt")
    data = torch.load(out, weights_only=True)
    assert data["policy"]["trained_iterations"] == 2
    chosen = torch.load(run / "model_1.pt", weights_only=True)["actor_state_dict"]
    assert all(torch.equal(data["actor_state_dict"][k], chosen[k]) for k in chosen)
    with pytest.raises(ValueError, match=r"no model_7.pt; its checkpoints: \[0, 1, 2\]"):
        export_policy(run, iteration=7)
