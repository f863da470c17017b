"""The training progress line: one line per iteration on the terminal (bar, steps, rate, the episode
means, time left), while rsl-rl's full iteration report goes to ``train.log``. With a curriculum the
line also shows its scoring steps (counted in the run's step total, apart from training), and with an
imitation phase its steps too ("scoring + imitation")."""

from __future__ import annotations

import contextlib
import io
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

__all__ = ["Progress"]


class Progress:
    """One line per iteration on the terminal; rsl-rl's full report goes to train.log."""

    def __init__(self, runner: Any, log_file: io.TextIOBase, stream: Any, total: int, quiet: bool,
                 scoring: Callable[[], int] | None = None, budget: int | None = None,
                 scoring_label: str = "scoring") -> None:
        self.runner, self.log_file, self.stream, self.total, self.quiet = runner, log_file, stream, total, quiet
        self.scoring_label = scoring_label
        self.scoring, self.budget = scoring, budget
        self.t0 = time.perf_counter()
        self.first: int | None = None
        original = runner.logger.log

        def log(it: int, *args: Any, **kwargs: Any) -> None:
            means = self._episode_means(runner.logger.ep_extras)
            with contextlib.redirect_stdout(self.log_file):
                original(it, *args, **kwargs)
            self.log_file.flush()
            self.line(it, kwargs, means)

        runner.logger.log = log

    @staticmethod
    def _episode_means(ep_extras: list[dict]) -> dict[str, float]:
        sums: dict[str, list[float]] = {}
        for ep in ep_extras:
            for k, v in ep.items():
                sums.setdefault(k, []).extend(torch.as_tensor(v).reshape(-1).tolist())
        return {k: float(np.mean(v)) for k, v in sums.items() if v}

    def line(self, it: int, kwargs: dict, means: dict[str, float]) -> None:
        if self.quiet:
            return
        if self.first is None:
            self.first = it
        done = it + 1 - self.first
        elapsed = time.perf_counter() - self.t0
        left = self.total - (it + 1)
        cfg = self.runner.cfg
        per_iteration = cfg["num_steps_per_env"] * self.runner.env.num_envs
        steps = (it + 1) * per_iteration
        if self.budget is not None:  # the budget ends the run first when it is the nearer end
            other = self.scoring() if self.scoring is not None else 0
            left = min(left, max(0, -(-(self.budget - steps - other) // per_iteration)))
        eta = elapsed / max(done, 1) * left
        collect, learn = kwargs.get("collect_time", 0.0), kwargs.get("learn_time", 0.0)
        fps = cfg["num_steps_per_env"] * self.runner.env.num_envs / max(collect + learn, 1e-9)
        bar_len = 20
        fraction = (it + 1) / self.total
        if self.budget is not None:
            fraction = max(fraction, (steps + (self.scoring() if self.scoring is not None else 0)) / self.budget)
        filled = min(bar_len, int(bar_len * fraction))
        parts = [
            f"[{'#' * filled}{'.' * (bar_len - filled)}] it {it + 1}/{self.total}",
            f"steps {steps:,}",
            f"{fps:,.0f}/s",
        ]
        if self.scoring is not None:
            parts[1] += f" + {self.scoring_label} {self.scoring():,}"
        if self.budget is not None:
            parts[1] += f" of {self.budget:,}"
        if "Episode/success" in means:
            parts.append(f"success {means['Episode/success']:.2f}")
            parts.append(f"collision {means['Episode/collision']:.2f}")
            parts.append(f"len {means['Episode/length']:.0f}")
            parts.append(f"episode PerfScore {means['Episode/perfscore']:.2f}")
        parts.append(f"eta {int(eta) // 3600}:{int(eta) // 60 % 60:02d}:{int(eta) % 60:02d}")
        print("  ".join(parts), file=self.stream, flush=True)
