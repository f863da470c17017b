"""How many threads torch and numba use in this process.

On a shared 2-core machine one thread each is the fast setting: numba's OpenMP pool at 2 threads next
to torch spins after every parallel kernel, and with the other core busy that slowed a GA3C-CADRL
forward pass about 100-fold (190 ms instead of 2 ms for 64 observations) and batched kernels 15-fold.
Parallelism then comes from processes (`marl_evo.executors`).

The order matters: torch and numba share one OpenMP runtime (the first ``libgomp.so.1`` loaded, torch's),
and numba launching its thread pool sets that runtime's thread count to numba's pool size; torch, once it
has read its count, follows. Set after torch, numba's first ``set_num_threads`` could put torch back on 2
threads: the demo's training ran its updates on 2 threads that wait for each other, 6x slower beside two
busy processes instead of 2x. numba goes first, torch second, and the result is checked.
"""

from __future__ import annotations


def limit_threads(n: int = 1) -> None:
    """Run torch and numba kernels on ``n`` threads each (numba at most its configured pool size)."""
    import numba

    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))  # launches numba's pool first
    import torch

    torch.set_num_threads(n)
    if torch.get_num_threads() != n:  # pragma: no cover - a runtime that ignores the request
        raise RuntimeError(f"torch.set_num_threads({n}) left torch on {torch.get_num_threads()} threads")


def current_threads() -> tuple[int, int]:
    """(torch threads, numba threads) of this process, for `restore_threads`."""
    import numba
    import torch

    return torch.get_num_threads(), numba.get_num_threads()


def restore_threads(saved: tuple[int, int]) -> None:
    """Set (torch threads, numba threads) back to ``saved`` (numba first, for the reason above)."""
    import numba
    import torch

    numba.set_num_threads(saved[1])
    torch.set_num_threads(saved[0])
