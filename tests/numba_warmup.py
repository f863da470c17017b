"""Compile the numba kernels once before the suite's workers start (run by `conftest.py`, one process per
part, the parts side by side): on a fresh clone each of the two workers would otherwise compile the same
kernels for itself, about a minute and a half of both cores. Each part runs one short episode of the
planners whose kernels it compiles; numba's on-disk cache then serves every worker.

    python tests/numba_warmup.py planner|oracle CACHE_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PARTS = {  # policies (and whether with the ceiling) whose kernels each part compiles
    "planner": (("wp+predictive", False),),
    "oracle": (("wp+mpc", False), ("oracle", True)),
}


def main(part: str, cache: str) -> None:
    import contextlib
    import io

    from marl_evo.cli import main as cli

    config = str(REPO / "envs" / "paper_moderate.toml")
    for policy, ceiling in PARTS[part]:
        args = ["evaluate", "--no-progress", "--policy", policy, "--config", config, "--episodes", "1",
                "--num-envs", "1"] + (["--ceiling", "--ceiling-cache", cache] if ceiling else [])
        with contextlib.redirect_stdout(io.StringIO()):
            cli(args)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
