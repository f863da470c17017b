"""Thread limits: torch and numba on the requested number of threads, whatever the import order."""

from __future__ import annotations

import subprocess
import sys

import pytest

CHECK = """
import torch  # torch's OpenMP runtime loads first and is used, as in every marl-evo command
torch.get_num_threads()  # asked once, as the training loop and the scorer do
{before}
from marl_evo.threads import limit_threads
limit_threads({n})
import numba
print(torch.get_num_threads(), numba.get_num_threads())
"""


@pytest.mark.parametrize("before", ["", "torch.set_num_threads(1)", "import numba; numba.set_num_threads(1)"])
def test_limit_threads_leaves_torch_and_numba_on_one_thread(before):
    """numba launching its pool used to put torch back on the CPU count (2 spinning threads in training)."""
    out = subprocess.run([sys.executable, "-c", CHECK.format(before=before, n=1)], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.split() == ["1", "1"]


def test_restore_threads_gives_back_what_was_saved():
    import numba
    import torch

    from marl_evo.threads import current_threads, limit_threads, restore_threads

    saved = current_threads()
    try:
        limit_threads(1)
        assert current_threads() == (1, 1)
        restore_threads((1, 1))
        assert (torch.get_num_threads(), numba.get_num_threads()) == (1, 1)
    finally:
        restore_threads(saved)
