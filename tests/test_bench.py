"""The simulation and learning benchmarks run and report every row (figures are not judged here)."""

from __future__ import annotations

import math

import pytest

from marl_evo.bench import evaluation, learning, simulation


def test_simulation_rows():
    rows = simulation.rows(quick=True)
    names = [name for name, _, _ in rows]
    assert any(n.startswith("scenario drawing, hardest") for n in names) and len(names) == len(set(names))
    assert all(value > 0 and math.isfinite(value) for _, value, _ in rows)


def test_learning_rows_put_the_environment_beside_the_learner():
    rows = {name: (value, unit) for name, value, unit in learning.rows(quick=True)}
    # (an environment-side row is inf when a noisy timing puts the learner above end to end)
    assert len(rows) == 16 and all(value > 0 for value, _ in rows.values())
    assert sum(unit == "samples/s" for _, unit in rows.values()) == 11
    assert any("prefetched in a worker" in n for n in rows) and any("learner alone" in n for n in rows)
    assert sum("environment side alone" in n for n in rows) == 2
    # the shipped model's learner with its fixed features cached and computed, and their ratio
    shipped = [n for n in rows if "shipped model (ppo_open_arena.toml)" in n]
    assert len(shipped) == 2 and any("cached per sample" in n for n in shipped)
    assert any("computed in every pass" in n for n in shipped)
    (ratio_name,) = [n for n, (_, unit) in rows.items() if unit == "x" and "cached" in n]
    cached, computed = (rows[n][0] for n in sorted(shipped))
    assert rows[ratio_name][0] == pytest.approx(cached / computed)
    # the shipped model end to end over its learner alone, features once per observation and per group
    ratios = [n for n, (_, unit) in rows.items() if unit == "x" and "end to end / learner alone" in n]
    assert len(ratios) == 4 and any("(before)" in n for n in ratios)
    # and with the update overlapped in a learner process, beside the serial loop of the same run
    (serial,) = [n for n in ratios if "serial loop" in n]
    (overlapped,) = [n for n in ratios if "update overlapped" in n]
    e2e = {k: rows[n][0] for n in rows for k in ("serial loop", "overlapped")
           if k in n and rows[n][1] == "samples/s"}
    assert rows[overlapped][0] / rows[serial][0] == pytest.approx(e2e["overlapped"] / e2e["serial loop"])


def test_feature_cache_rows_need_a_model_with_features(tmp_path):
    """A config whose models compute no fixed features has nothing to compare: a clear error."""
    env = (learning.SHIPPED_CONFIG.parents[1] / "envs" / "ga3c_open_arena.toml").as_posix()
    config = tmp_path / "mlp.toml"
    config.write_text(
        f'num_envs = 2\n[env]\nfile = "{env}"\n'
        '[actor]\nclass_name = "rsl_rl.models:MLPModel"\nhidden_dims = [8]\n'
        '[actor.distribution_cfg]\nclass_name = "GaussianDistribution"\n'
        '[critic]\nclass_name = "rsl_rl.models:MLPModel"\nhidden_dims = [8]\n'
    )
    with pytest.raises(ValueError, match="no fixed features"):
        learning.feature_cache_rows(config=config, num_envs=2, steps=2, repeats=1)


def test_evaluation_throughput_of_a_policy_and_of_the_navigator():
    for spec in ("straight", "wp+straight"):
        eps, n = evaluation.episodes_per_second(spec, 4, 1, num_envs=4, end_on_collision=False)
        assert n == 4 and eps > 0 and math.isfinite(eps)


def test_replan_row_plans_the_nine_room_path():
    seconds, length = evaluation.replan_seconds(2)
    assert seconds > 0 and math.isfinite(seconds)
    assert 60.0 < length < 200.0  # the 9-room map's longest path, far beyond the 30 s suite limit


def test_oracle_rows():
    from marl_evo.bench import oracle

    rows = oracle.rows(quick=True)
    assert len(rows) == 3 and all(unit == "s/episode" and 0 < value < 60 for _, value, unit in rows[:2])
    assert rows[2][2] == "ms" and 0 < rows[2][1] < 1000
    assert rows[1][1] <= rows[0][1]  # recording the future is part of the whole


def test_load_rows_time_training_alone_and_beside_busy_loops(monkeypatch):
    from marl_evo.bench import load

    class FakeRunner:  # the timing of a real run is the bench's job; here: which figures and their arithmetic
        class env:
            @staticmethod
            def close():
                pass

    spinning = []
    monkeypatch.setattr(load, "ppo_runner", lambda *a, **k: FakeRunner())
    def fake_learn(runner, iterations):
        busy = [p for p in __import__("multiprocessing").active_children() if p.is_alive()]
        spinning.append(len(busy))
        return 0.2 if busy else 0.1
    monkeypatch.setattr(load, "time_learn", fake_learn)

    def fake_curriculum_run(curriculum, env, num_envs, steps, iterations):
        busy = [p for p in __import__("multiprocessing").active_children() if p.is_alive()]
        spinning.append(len(busy))
        assert curriculum.endswith("population.toml")
        return {"elapsed": 0.3 if busy else 0.1, "samples": num_envs * steps * iterations}
    monkeypatch.setattr(load, "curriculum_run", fake_curriculum_run)
    rows = load.rows(quick=True)
    cores = __import__("os").cpu_count()
    assert spinning == [0, cores, 0, cores]  # alone, then beside one busy loop per core; PPO, then the curriculum
    assert [unit for _, _, unit in rows] == ["samples/s", "samples/s", "x"] * 2
    alone, beside, slowdown, c_alone, c_beside, c_slowdown = (value for _, value, _ in rows)
    assert abs(alone / beside - 2.0) < 1e-9 and abs(slowdown - 2.0) < 1e-9
    assert abs(c_alone / c_beside - 3.0) < 1e-9 and abs(c_slowdown - 3.0) < 1e-9
    assert "population curriculum" in rows[3][0]
    with load.BusyLoops(1) as hogs:  # the loops stop when the block ends
        assert all(p.is_alive() for p in hogs.procs)
    assert not any(p.is_alive() for p in hogs.procs)
