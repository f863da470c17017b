"""Training with ``goal = "waypoint"``: the run's policy saw the navigator's waypoints and is evaluated as
``wp+RUN_DIR``."""

from __future__ import annotations

import json

import pytest
import torch
from training_helpers import TINY_ENV, tiny, write

from marl_evo.cli import main
from marl_evo.config import EnvConfig
from marl_evo.policies import load
from marl_evo.policies.registry import NavigatorPolicy, TorchPolicy
from marl_evo.training import resolve_training_config, train


def test_goal_key_is_checked(tmp_path):
    with pytest.raises(ValueError, match=r"goal = 'plan': expected one of \['goal', 'waypoint'\]"):
        resolve_training_config(tiny(goal="plan"), tmp_path, "tiny.toml")
    assert "goal" not in resolve_training_config(tiny(), tmp_path)  # default configs resolve as before
    assert resolve_training_config(tiny(goal="waypoint"), tmp_path)["goal"] == "waypoint"


def test_two_iterations_with_waypoint_goal_evaluate_as_wp_plus(tmp_path):
    config = write(tmp_path / "tiny.toml", tiny(iterations=2, goal="waypoint"))
    run = train(config, tmp_path / "runs", quiet=True, evaluate=False)
    assert 'goal = "waypoint"' in (run / "config.toml").read_text()
    env_file = tmp_path / "env.toml"
    env = EnvConfig.from_dict(TINY_ENV)
    env.to_toml(env_file)
    policy = load(f"wp+{run}", env)
    assert isinstance(policy, NavigatorPolicy) and isinstance(policy.inner, TorchPolicy)
    out = tmp_path / "eval.json"
    main(["evaluate", "--policy", f"wp+{run}", "--config", str(env_file), "--episodes", "2", "--seed", "0",
          "--json", str(out), "--threads", "1"])
    result = json.loads(out.read_text())
    assert result["policy"] == f"wp+{run}" and len(result["episodes"]) == 2


def test_a_waypoint_run_records_its_goal_and_is_finally_evaluated_inside_the_navigator(tmp_path):
    run = train(tiny(iterations=1, goal="waypoint"), tmp_path, name="wp", quiet=True)
    meta = torch.load(run / "policy.pt", weights_only=True)["policy"]
    assert meta["goal"] == "waypoint"
    assert json.loads((run / "evaluation.json").read_text())["policy"].startswith("wp+")
    plain = train(tiny(iterations=1), tmp_path, name="plain", quiet=True, evaluate=False)
    assert "goal" not in torch.load(plain / "policy.pt", weights_only=True)["policy"]


def test_a_waypoint_policy_on_its_own_warns(tmp_path):
    import warnings

    run = train(tiny(iterations=1, goal="waypoint"), tmp_path, name="wp", quiet=True, evaluate=False)
    for spec in (str(run), str(run / "policy.pt")):
        with pytest.warns(UserWarning, match=r"trained with the navigator's waypoint as its goal.*use wp\+"):
            load(spec)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            load(f"wp+{spec}")
    plain = train(tiny(iterations=1), tmp_path, name="plain", quiet=True, evaluate=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load(str(plain))


def test_guards_key_is_checked_and_the_run_is_evaluated_inside_its_guards(tmp_path):
    with pytest.raises(ValueError, match=r"guards = \['wall'\] need goal = 'waypoint'"):
        resolve_training_config(tiny(guards=["wall"]), tmp_path, "tiny.toml")
    with pytest.raises(ValueError, match="distinct names among"):
        resolve_training_config(tiny(goal="waypoint", guards=["wall", "wall"]), tmp_path, "tiny.toml")
    assert "guards" not in resolve_training_config(tiny(goal="waypoint"), tmp_path)
    resolved = resolve_training_config(tiny(goal="waypoint", guards=["crowd", "wall"]), tmp_path)
    assert resolved["guards"] == ["wall", "crowd"]
    run = train(tiny(iterations=1, goal="waypoint", guards=["wall", "crowd"]), tmp_path, name="g", quiet=True)
    assert json.loads((run / "evaluation.json").read_text())["policy"].startswith("wp+guard+crowd+")
