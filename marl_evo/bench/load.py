"""How training degrades beside other processes: PPO end to end alone and beside busy loops.

A tool on a shared machine should slow by no more than the share of the CPU it loses. This section
times the same short PPO run (`marl_evo.bench.learning`'s open-arena runner, scenarios prefetched in a
worker process, one torch and one numba thread) alone and beside ``cores`` busy loops (processes that
only spin), alternating so that both see the same machine. With the run's main loop and its prefetch
worker as two runnable processes beside ``cores`` spinning ones, a fair share of the cores would slow
it by about (2 + cores) / cores (2x on 2 cores); the rows give the measured slowdown beside that figure.
The same for a short training run of the population curriculum (paper ranges, scenarios drawn in the
loop, the curriculum's updates and scoring in this process, as in the demo): one runnable process
beside ``cores`` spinning ones, a fair share (1 + cores) / cores.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable
from pathlib import Path

import torch

from marl_evo.bench.learning import curriculum_run, ppo_runner, time_learn
from marl_evo.config import paper_ranges

Row = tuple[str, float, str]


def _spin(stop) -> None:  # a busy loop: pure Python, no system calls, until told to stop
    while not stop.is_set():
        for _ in range(100_000):
            pass


class BusyLoops:
    """``n`` spinning processes while the ``with`` block runs."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        # fork where there is one: a spawned child would import the package (and torch) before spinning
        self.ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self.stop = self.ctx.Event()
        self.procs: list = []

    def __enter__(self) -> BusyLoops:
        self.procs = [self.ctx.Process(target=_spin, args=(self.stop,), daemon=True) for _ in range(self.n)]
        for p in self.procs:
            p.start()
        time.sleep(0.5)  # let them start spinning
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()


def _alone_and_beside(seconds_per_sample: Callable[[], float], cores: int, repeats: int) -> tuple[float, float]:
    """Samples per second alone and beside ``cores`` busy loops, best of ``repeats`` alternating runs (so
    that both see the same machine)."""
    alone, beside = [], []
    for _ in range(repeats):
        alone.append(seconds_per_sample())
        with BusyLoops(cores):
            beside.append(seconds_per_sample())
    return 1 / min(alone), 1 / min(beside)


def _rows(what: str, alone: float, beside: float, cores: int, runnable: int) -> list[Row]:
    """The three rows of one measurement; ``runnable`` processes of ours share the cores with the loops."""
    fair = (runnable + cores) / cores
    return [
        (f"{what}, alone", alone, "samples/s"),
        (f"the same beside {cores} busy loop(s)", beside, "samples/s"),
        (f"slowdown beside {cores} busy loop(s) (a fair share of {cores} core(s): {fair:.1f}x)", alone / beside, "x"),
    ]


def rows(quick: bool = False) -> list[Row]:
    cores = os.cpu_count() or 1
    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 1 if quick else 4
    batch = num_envs * steps
    torch.manual_seed(0)
    runner = ppo_runner(num_envs, steps, prefetch=True)
    try:
        a, b = _alone_and_beside(lambda: time_learn(runner, iterations) / (iterations * batch), cores,
                                 1 if quick else 2)
    finally:
        runner.env.close()
    # the main loop and its prefetch worker: two runnable processes
    return _rows(f"PPO end to end, {num_envs} envs x {steps} steps", a, b, cores, 2) + curriculum_rows(quick, cores)


def curriculum_rows(quick: bool = False, cores: int | None = None) -> list[Row]:
    """A population-curriculum training run alone and beside ``cores`` busy loops (module docstring)."""
    cores = cores or os.cpu_count() or 1
    population = str(Path(__file__).resolve().parents[2] / "curricula" / "population.toml")
    env = paper_ranges().base.to_dict()
    num_envs, steps, iterations = (16, 16, 2) if quick else (64, 32, 4)

    def seconds_per_sample() -> float:
        r = curriculum_run(population, env, num_envs, steps, iterations)
        return r["elapsed"] / r["samples"]

    a, b = _alone_and_beside(seconds_per_sample, cores, 1 if quick else 2)
    return _rows(f"PPO with the population curriculum, {num_envs} envs x {steps} steps", a, b, cores, 1)
