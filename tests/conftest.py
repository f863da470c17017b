"""Shared fixtures: where the published GA3C-CADRL checkpoint lives, if it is there at all; one local
2-CPU Ray cluster for every Ray test of a session; one torch and one numba thread in each of the
suite's worker processes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    """The ``shared/`` folder beside the repository (override with MARL_EVO_SHARED)."""
    return Path(os.environ.get("MARL_EVO_SHARED", REPO_ROOT.parent / "shared"))


def pytest_configure(config: pytest.Config) -> None:
    """In a pytest-xdist worker (the suite runs two, `pyproject.toml`), torch and numba on one thread each:
    two workers with two threads each on a 2-core machine wait for each other's threads
    (`marl_evo.threads`). In the process that starts the workers, where numba's cache is cold (a fresh
    clone), the kernels are compiled once first (`numba_warmup.py`), not once in each worker."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        from marl_evo.threads import limit_threads

        limit_threads(1)
    elif getattr(config.option, "numprocesses", None) and _numba_cache_cold():
        _warm_numba_cache()


def _numba_cache_cold() -> bool:
    """No cached `steer` kernel (the last a warm-up compiles) where numba keeps its cache."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    where = Path(root) if root else REPO_ROOT / "marl_evo" / "oracle" / "__pycache__"
    return not any(where.rglob("steer.steer-*.nbi")) if where.exists() else True


def _warm_numba_cache() -> None:
    import subprocess
    import sys
    import tempfile

    from numba_warmup import PARTS

    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1", MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as cache:
        script = str(Path(__file__).with_name("numba_warmup.py"))
        parts = [subprocess.Popen([sys.executable, script, part, cache], env=env, stdout=subprocess.DEVNULL)
                 for part in PARTS]
        for p in parts:
            p.wait()


@pytest.fixture(autouse=True, scope="session")
def _ceiling_cache(tmp_path_factory):
    """Kept ceilings go to a folder of the test session, never to the user's cache."""
    old = os.environ.get("MARL_EVO_CACHE")
    os.environ["MARL_EVO_CACHE"] = str(tmp_path_factory.mktemp("marl-evo-cache"))
    yield
    if old is None:
        os.environ.pop("MARL_EVO_CACHE", None)
    else:
        os.environ["MARL_EVO_CACHE"] = old


@pytest.fixture(scope="session")
def ga3c_dir() -> Path:
    path = shared_dir() / "ga3c_cadrl"
    if not (path / "network_01900000.index").exists():
        pytest.skip(f"published GA3C-CADRL checkpoint not found at {path} (set MARL_EVO_SHARED)")
    return path


@pytest.fixture(scope="session")
def ga3c_prefix(ga3c_dir: Path) -> str:
    return str(ga3c_dir / "network_01900000")


@pytest.fixture(scope="session")
def ray_cluster():
    ray = pytest.importorskip("ray", reason="Ray is not installed (optional extra: pip install 'marl-evo[ray]')")
    here = Path(__file__).resolve().parent
    path = os.pathsep.join([str(here / "evaluation"), str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})  # workers import the test helpers
    yield ray
    ray.shutdown()
