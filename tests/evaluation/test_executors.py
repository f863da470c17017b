"""Executors: the same results in-process, on 1 or 2 local workers and on Ray; retries; the chunk store."""

from __future__ import annotations

import json

import pytest
from evaluation_helpers import die_once, square

from marl_evo.executors import ChunkError, ChunkStore, run_chunks

TASKS = {f"c{i}": {"numbers": list(range(i, i + 3))} for i in range(6)}
EXPECTED = {k: {"values": [x * x for x in v["numbers"]]} for k, v in TASKS.items()}


@pytest.mark.parametrize("workers", [0, 1, 2])
def test_local_workers_give_the_same_results_in_task_order(workers):
    out = run_chunks(square, TASKS, workers=workers)
    assert out == EXPECTED and list(out) == list(TASKS)


def test_a_killed_worker_is_replaced_and_its_chunk_rerun(tmp_path):
    tasks = {k: dict(v, marker=str(tmp_path / f"{k}.died"), die=k == "c1") for k, v in TASKS.items()}
    store = ChunkStore(tmp_path / "chunks.jsonl", "fp")
    out = run_chunks(die_once, tasks, workers=2, store=store)
    assert out == EXPECTED
    assert (tmp_path / "c1.died").exists()
    lines = (tmp_path / "chunks.jsonl").read_text().splitlines()
    keys = [json.loads(line)["key"] for line in lines[1:]]
    assert sorted(keys) == sorted(TASKS)  # every chunk saved exactly once


def test_failures_are_retried_then_reported(tmp_path):
    calls = []

    def flaky(task):
        calls.append(task["numbers"][0])
        if calls.count(task["numbers"][0]) == 1:
            raise RuntimeError("first try fails")
        return square(task)

    assert run_chunks(flaky, TASKS, workers=0, retries=1) == EXPECTED

    def broken(task):
        raise RuntimeError("always")

    with pytest.raises(ChunkError, match="'c0' failed on all 3 tries.*always"):
        run_chunks(broken, TASKS, workers=0, retries=2)


def test_store_resumes_and_refuses_other_settings(tmp_path):
    path = tmp_path / "chunks.jsonl"
    seen = []

    def counting(task):
        seen.append(task["numbers"][0])
        if len(seen) == 4:
            raise KeyboardInterrupt  # an interruption: not retried
        return square(task)

    with pytest.raises(KeyboardInterrupt):
        run_chunks(counting, TASKS, workers=0, store=ChunkStore(path, "fp"))
    with path.open("a") as fh:
        fh.write('{"key": "c5", "result": {"val')  # a torn last line from a killed writer
    seen.clear()
    out = run_chunks(counting, TASKS, workers=0, store=ChunkStore(path, "fp"))
    assert out == EXPECTED
    assert seen == [3, 4, 5]  # c0..c2 came from the store
    with pytest.raises(ValueError, match="other settings"):
        run_chunks(square, TASKS, workers=0, store=ChunkStore(path, "another"))
    assert ChunkStore.read(path) == EXPECTED  # reading a finished store needs no settings
    with pytest.raises(ValueError, match="no such chunk store"):
        ChunkStore.read(tmp_path / "missing.jsonl")


def test_bad_arguments():
    with pytest.raises(ValueError, match="executor"):
        run_chunks(square, TASKS, executor="dask")
    with pytest.raises(ValueError, match="workers"):
        run_chunks(square, TASKS, workers=-1)


def test_ray_gives_the_same_results_and_survives_a_dead_worker(ray_cluster, tmp_path):
    assert run_chunks(square, TASKS, executor="ray") == EXPECTED
    tasks = {k: dict(v, marker=str(tmp_path / f"{k}.died"), die=k == "c2") for k, v in TASKS.items()}
    assert run_chunks(die_once, tasks, executor="ray", store=ChunkStore(tmp_path / "c.jsonl", "fp")) == EXPECTED
    assert (tmp_path / "c2.died").exists()
