"""How many threads torch and numba use in this process.

On a shared 2-core machine one thread each is the fast setting: numba's OpenMP pool at 2 threads next
to torch spins after every parallel kernel, and with the other core busy that slowed a GA3C-CADRL
forward pass about 100-fold (190 ms instead of 2 ms for 64 observations) and batched kernels 15-fold.
Parallelism then comes from processes (`marl_evo.executors`).
"""

from __future__ import annotations


def limit_threads(n: int = 1) -> None:
    """Run torch and numba kernels on ``n`` threads each (numba at most its configured pool size)."""
    import torch

    torch.set_num_threads(n)
    import numba

    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
