"""Stored results are keyed on a scripted planner's version: a changed planner never reuses its old ones."""

from __future__ import annotations

from marl_evo.config import EnvConfig
from marl_evo.evaluation.plan import EvalPoint, Protocol, plan_settings
from marl_evo.executors import fingerprint
from marl_evo.planning.predictive import PredictivePlanner
from marl_evo.policies.registry import behaviour_version


def test_a_new_planner_version_changes_the_fingerprints_and_nothing_else(monkeypatch):
    protocol = Protocol(episodes=2)
    points = {spec: [EvalPoint("a", EnvConfig(), spec)] for spec in ("predictive", "wp+predictive", "mpc")}
    before = {spec: fingerprint(plan_settings(p, protocol)) for spec, p in points.items()}
    assert behaviour_version("wp+predictive") == PredictivePlanner.version
    assert "robot_version" not in points["mpc"][0].to_dict()  # version 1: the key stores had before
    monkeypatch.setattr(PredictivePlanner, "version", PredictivePlanner.version + 1)
    after = {spec: fingerprint(plan_settings(p, protocol)) for spec, p in points.items()}
    assert after["predictive"] != before["predictive"] and after["wp+predictive"] != before["wp+predictive"]
    assert after["mpc"] == before["mpc"]
