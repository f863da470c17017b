"""The curriculum study: its config, its sets, its checkpoint choice, its figures, and a quick run."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import pytest

from marl_evo.study import load_study, run_study
from marl_evo.study.config import SetSpec
from marl_evo.study.report import set_metrics
from marl_evo.study.run import training_config, validation_checkpoints
from marl_evo.study.sets import evaluation_sets
from marl_evo.vec_env import TRAINING_SEED_BASE

REPO = Path(__file__).resolve().parents[2]
STUDY = REPO / "curricula" / "study.toml"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    body = STUDY.read_text()
    for name in ("training", "ranges"):
        body = body.replace(f'{name} = "../', f'{name} = "{REPO}/')
    body = body.replace('curriculum = "', f'curriculum = "{REPO}/curricula/')
    path.write_text(body + text)
    return path


def test_shipped_study_loads_and_every_method_trains_the_same_learner():
    study = load_study(STUDY)
    assert [m.name for m in study.methods] == ["uniform", "fixed_hardest", "ect", "population", "learnability"]
    configs = [training_config(study, m, 1) for m in study.methods]
    for c in configs:
        assert c["total_steps"] == study.total_steps and c["seed"] == 1
        rest = {k: v for k, v in c.items() if k != "curriculum"}
        assert rest == {k: v for k, v in configs[0].items() if k != "curriculum"}
    assert len({c["curriculum"] for c in configs}) == len(configs)


@pytest.mark.parametrize("extra, pattern", [
    ("\nbogus = 1\n", r"unknown key\(s\) \['bogus'\]"),
    ("\n[[methods]]\nname = \"x\"\ncurriculum = \"{REPO}/curricula/uniform.toml\"\ngoal = \"nowhere\"\n", r"goal = 'nowhere'.*'waypoint'"),
])
def test_config_errors_name_the_key(tmp_path, extra, pattern):
    extra = extra.replace("{REPO}", str(REPO))
    with pytest.raises(ValueError, match=pattern):
        load_study(_write(tmp_path, extra))


def test_set_ranges_are_checked():
    with pytest.raises(ValueError, match=r"ranges.pedestrian_number = \[40, 20\]"):
        SetSpec.from_dict("t", {"configs": 1, "episodes": 1, "seed": 0, "ranges": {"pedestrian_number": [40, 20]}})


def test_sets_are_fixed_held_out_and_out_of_range():
    study = load_study(STUDY)
    validation, tests = evaluation_sets(study)
    again_validation, again = evaluation_sets(study)
    assert validation == again_validation and tests == again
    uniform, hardest, outside = tests
    assert len(uniform.configs) >= 300 and len(hardest.configs) == 7
    assert {c for _, c in validation.configs}.isdisjoint({c for _, c in uniform.configs})
    every_seed = [s for eval_set in (validation, *tests) for s in eval_set.seeds]
    assert max(every_seed) < TRAINING_SEED_BASE
    assert len(set(validation.seeds) | set(uniform.seeds) | set(hardest.seeds) | set(outside.seeds)) == len(every_seed)
    for _, c in outside.configs:
        assert 6 <= c.room_number <= 9 and 20 <= c.pedestrian_number <= 40 and c.pedestrian_speed == 2.5
    for (name, c) in hardest.configs:
        variable = name.split()[-1]
        assert getattr(c, variable) != getattr(study_moderate(study), variable) or variable == "convexity"


def test_every_drawn_set_takes_ranges_of_its_own_and_the_hardest_set_none(tmp_path):
    body = _write(tmp_path, "").read_text()
    body = body.replace("[validation]\n", "[validation]\nranges = { room_number = [1, 1] }\n")
    body = re.sub(r"\[test.uniform\].*\n", "[test.uniform]\nranges = { room_number = [2, 3] }\n", body)
    (tmp_path / "study.toml").write_text(body)
    validation, (uniform, _, outside) = evaluation_sets(load_study(tmp_path / "study.toml"))
    assert {c.room_number for _, c in validation.configs} == {1}
    assert {c.room_number for _, c in uniform.configs} == {2, 3}
    assert {c.room_number for _, c in outside.configs} <= set(range(6, 10))
    shipped_validation, _ = evaluation_sets(load_study(STUDY))  # no ranges of its own: the training ranges
    assert {c.room_number for _, c in shipped_validation.configs} == set(range(5))
    hardest = re.sub(r"\[test.hardest\].*\n", "[test.hardest]\nranges = { room_number = [1, 1] }\n", body)
    (tmp_path / "study.toml").write_text(hardest)
    with pytest.raises(ValueError, match=r"test.hardest: unknown key\(s\) \['ranges'\]"):
        load_study(tmp_path / "study.toml")


def study_moderate(study):
    from marl_evo.config import VariableRanges

    return VariableRanges.from_toml(study.ranges).moderate()


def test_validation_checkpoints_every_budget_step_and_the_last():
    points = [(it, (it + 1) * 100, Path(f"model_{it}.pt")) for it in range(0, 30, 2)]
    chosen = validation_checkpoints(points, 700)
    assert [p[1] for p in chosen] == [700, 1500, 2100, 2900]  # 2900: the 2800 point and the last
    assert [p[1] for p in validation_checkpoints(points, 1000)] == [1100, 2100, 2900]  # the last, off the grid
    assert validation_checkpoints([], 10) == []


def _rec(reached: bool, walls: int = 0, peds: int = 0, perf: float = 0.0) -> dict:
    return {"reached": reached, "wall_collisions": walls, "pedestrian_collisions": peds, "perfscore": perf}


def test_set_metrics():
    by_config = {f"c{i}": [_rec(True, perf=1.0)] * 4 for i in range(18)}
    by_config["bad"] = [_rec(False, walls=2, perf=-1.0)] * 4
    by_config["half"] = [_rec(True, perf=1.0), _rec(True, peds=1, perf=0.5), _rec(False), _rec(True, perf=1.0)]
    m = set_metrics(by_config)
    assert m["configs"] == 20 and m["episodes"] == 80
    assert m["success"] == pytest.approx((72 + 2) / 80)
    assert m["worst10"] == pytest.approx((0.0 + 0.5) / 2)  # the 2 worst of 20 configs
    assert m["reach"] == pytest.approx((72 + 3) / 80)
    assert m["collisions"] == pytest.approx((8 + 1) / 80)


def test_quick_study_runs_resumes_and_reports(tmp_path):
    study = _one_episode_sets(load_study(STUDY).quick())
    data = run_study(study, tmp_path, workers=0, quiet=True)
    assert set(data["methods"]) == {"uniform", "fixed_hardest"}
    for per_set in data["methods"].values():
        assert set(per_set) == {"uniform", "hardest", "out_of_range"}
        for metric in per_set["uniform"].values():
            assert len(metric["per_seed"]) == 2 and metric["low"] <= metric["mean"] <= metric["high"]
    for run in data["runs"].values():
        assert run["training_steps"] >= study.total_steps and run["curve"]
        assert run["chosen_iteration"] in [it for _s, _v, it in run["curve"]]
    assert "straight" in data["baselines"]
    text = (tmp_path / "curriculum.md").read_text()
    assert "| uniform |" in text and "worst 10%" in text and (tmp_path / "curves.png").stat().st_size > 0
    stored = json.loads((tmp_path / "study.json").read_text())
    assert stored["study"]["total_steps"] == study.total_steps
    # a rerun trains nothing and evaluates nothing again: the same figures from the stores
    mtimes = {p: p.stat().st_mtime for p in tmp_path.glob("runs/*/*/model_*.pt")}
    again = run_study(study, tmp_path, workers=0, quiet=True)
    assert again["methods"] == data["methods"] or _nan_equal(again["methods"], data["methods"])
    assert mtimes == {p: p.stat().st_mtime for p in tmp_path.glob("runs/*/*/model_*.pt")}
    # shipping: the curriculum run with the best validation success and the uniform run of its seed
    from marl_evo.policies import load
    from marl_evo.study.ship import choose_shipped, ship

    picks = choose_shipped(data)
    assert picks["curriculum"].startswith("fixed_hardest/") and picks["dr"] == "uniform/" + picks["curriculum"].split("/")[1]
    written = ship(tmp_path, tmp_path / "policies")
    for name in ("ppo_rooms_curriculum", "ppo_rooms_dr"):
        assert load(str(written[name])).meta["trained_iterations"] >= 1
        card = written[f"{name}.md"].read_text()
        assert "Held-out figures" in card and "| (a) configs drawn uniformly" in card


def _one_episode_sets(study):
    """The study with one episode per config in each of its sets (the tests here check the machinery)."""
    return replace(study, validation=replace(study.validation, episodes=1),
                   test_uniform=replace(study.test_uniform, episodes=1),
                   test_hardest=replace(study.test_hardest, episodes=1),
                   test_out_of_range=replace(study.test_out_of_range, episodes=1))


def _nan_equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_nan_equal(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_nan_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def test_evaluation_modes_are_checked_and_default_to_the_training_goal(tmp_path):
    from marl_evo.study.config import Method

    assert Method("a", STUDY).modes == ("plain",)
    assert Method("a", STUDY, goal="waypoint").modes == ("wp+",)
    both = Method("a", STUDY, evaluate=("plain", "wp+"))
    assert both.row("plain") == "a" and both.row("wp+") == "a (wp+)"
    assert both.test_key("a/seed1@3", "plain") == "a/seed1@3" and both.test_key("a/seed1@3", "wp+") == "a/seed1@3#wp+"
    extra = f'\n[[methods]]\nname = "x"\ncurriculum = "{REPO}/curricula/uniform.toml"\nevaluate = ["plain", "alone"]\n'
    with pytest.raises(ValueError, match=r"methods.x: evaluate = \['plain', 'alone'\]; expected distinct modes of \['plain', 'wp\+'\]"):
        load_study(_write(tmp_path, extra))


def test_quick_waypoint_study_tests_each_mode(tmp_path):
    study = load_study(REPO / "curricula" / "study_waypoint.toml").quick()
    assert [(m.name, m.goal, m.modes) for m in study.methods] == [
        ("uniform", "goal", ("plain", "wp+")), ("uniform_waypoint", "waypoint", ("wp+",))]
    # the modes, not the seeds or the sets' sizes, are under test here: one seed, one episode per config
    study = replace(_one_episode_sets(study), seeds=study.seeds[:1])
    data = run_study(study, tmp_path, workers=0, quiet=True)
    assert list(data["methods"]) == ["uniform", "uniform (wp+)", "uniform_waypoint"]
    keys = {json.loads(line)["key"].split("|")[0] for line in (tmp_path / "test.jsonl").read_text().splitlines()[1:]}
    plain = [k for k in keys if k.startswith("uniform/") and "#" not in k]
    # the same chosen checkpoints, alone and inside the navigator; the waypoint runs only inside it
    assert len(plain) == 1 and sorted(k + "#wp+" for k in plain) == sorted(k for k in keys if k.endswith("#wp+"))
    assert len([k for k in keys if k.startswith("uniform_waypoint/")]) == 1
    for key, run in data["runs"].items():
        assert ("test wp+" in run) == key.startswith("uniform/")
    assert "| uniform (wp+) |" in (tmp_path / "curriculum.md").read_text()


def test_a_baseline_that_does_not_load_is_refused_before_training(tmp_path):
    study = replace(load_study(STUDY).quick(), baselines=("straight", "../policies/no_such_policy.pt"))
    with pytest.raises(ValueError, match=r"baselines: '../policies/no_such_policy.pt' does not load"):
        run_study(study, tmp_path / "out", workers=0, quiet=True)
    assert not (tmp_path / "out").exists()


def test_scoring_steps_count_the_updates_made_at_or_before_a_training_step(tmp_path):
    """A log record's step holds training plus the scoring before its update; the study's count of
    scoring steps at a training step must include the update made at that step."""
    import json as _json

    from marl_evo.curriculum.log import LOG_NAME
    from marl_evo.study.run import _scoring_steps

    records = [{"step": 0, "scoring_steps": 500}, {"step": 2048 + 500, "scoring_steps": 900},
               {"step": 4096 + 900, "scoring_steps": 1200}]
    (tmp_path / LOG_NAME).write_text("".join(_json.dumps(r) + "\n" for r in records))
    assert [_scoring_steps(tmp_path, s) for s in (0, 2047, 2048, 4096, 10_000)] == [500, 500, 900, 1200, 1200]
