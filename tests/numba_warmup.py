"""Compile the numba kernels once before the suite's workers start (run by `conftest.py`, one process per
part, the parts side by side): on a fresh clone each of the two workers would otherwise compile the same
kernels for itself, about a minute and a half of both cores. Each part runs one short episode of the
planners whose kernels it compiles (`predictive` alone for the walls-only navigation field; the gap
planner's by one direct call); numba's on-disk cache then serves every worker.

    python tests/numba_warmup.py planner|oracle CACHE_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PARTS = {  # (policy, config, with the ceiling) whose kernels each part compiles
    "planner": (("wp+predictive", "paper_hardest", False), ("predictive", "paper_moderate", False)),
    "oracle": (("wp+mpc", "paper_moderate", False), ("oracle", "paper_moderate", True)),
}


def main(part: str, cache: str) -> None:
    import contextlib
    import io

    from marl_evo.cli import main as cli

    for policy, name, ceiling in PARTS[part]:
        config = str(REPO / "envs" / f"{name}.toml")
        args = ["evaluate", "--no-progress", "--policy", policy, "--config", config, "--episodes", "1",
                "--num-envs", "1"] + (["--ceiling", "--ceiling-cache", cache] if ceiling else [])
        with contextlib.redirect_stdout(io.StringIO()):
            cli(args)
    if part == "planner":  # the gap planner's kernels (a waypoint out of sight), which no short episode reaches
        import numpy as np

        from marl_evo.planning.gap_planner import gap_waypoints

        ranges = np.full((2, 360), 6.0)
        ranges[:, 80:120] = 1.0
        gap_waypoints(ranges, np.array([[5.0, 0.5], [3.0, -2.0]]), np.array([0.5, 0.5]), 6.0)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
