"""Run keyed chunks of work in-process, on a local process pool (the default) or on a Ray cluster.

Work is a mapping ``key -> task``; ``fn(task)`` computes one chunk (tens of milliseconds or more, so
that process overheads stay small) and returns a JSON-ready result. `run_chunks` returns the results
keyed and in the order of the tasks, whatever ran them and in whatever order they finished, so the
figures a caller combines from them do not depend on the executor or the number of workers (as long
as ``fn`` itself is deterministic).

* A chunk that raises, or whose worker process dies (killed, out of memory, ``os._exit``), is run
  again, up to ``retries`` more times; its result is kept once.
* With a `ChunkStore`, every finished chunk is appended to a JSONL file as it completes; a later run
  with the same store skips the chunks already there, so an interrupted run resumes where it stopped.
  The store's first line holds a fingerprint of the work's settings, and a store written for other
  settings is refused rather than mixed in.

Executors: ``"local"`` with ``workers = 0`` runs in this process; ``workers >= 1`` uses a
`concurrent.futures.ProcessPoolExecutor`, keeping at most ``workers`` chunks in flight (its workers
fork from a fork server that has imported the package once, so they start in milliseconds and never
inherit torch's or numba's threads; "spawn" where there is no fork server); ``"ray"`` submits every chunk as a Ray task
(``ray.init(address)``; a local cluster of ``workers`` CPUs when no address is given). Ray is an
optional extra (``pip install "marl-evo[ray]"``), imported only when asked for. Each worker runs its
chunks on one torch thread and one numba thread (`marl_evo.threads.limit_threads`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from marl_evo.threads import limit_threads

__all__ = ["EXECUTORS", "ChunkError", "ChunkStore", "fingerprint", "run_chunks"]

EXECUTORS = ("local", "ray")
STORE_FORMAT = "marl-evo-chunks-1"


class ChunkError(RuntimeError):
    """A chunk failed on every try."""


def fingerprint(settings: Any) -> str:
    """A short stable hash of JSON-ready settings (what a store's chunks were computed for)."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class ChunkStore:
    """Finished chunks of one piece of work, one JSON line each, after a header line with the settings'
    fingerprint. Appends are flushed and synced, so a killed run loses at most the chunk being written
    (a torn last line is dropped when the store is next opened)."""

    def __init__(self, path: str | Path, fingerprint: str | None) -> None:
        self.path = Path(path)
        self.fingerprint = fingerprint

    @classmethod
    def read(cls, path: str | Path) -> dict[str, Any]:
        """The chunks of an existing store, whatever settings they were computed for (to report on them)."""
        if not Path(path).is_file():
            raise ValueError(f"{path}: no such chunk store")
        return cls(path, None).load()

    def load(self) -> dict[str, Any]:
        """The chunks already saved (empty if the file does not exist yet)."""
        if not self.path.exists():
            return {}
        raw = self.path.read_bytes()
        if raw and not raw.endswith(b"\n"):  # a torn last line: drop it so that appends stay line-aligned
            raw = raw[: raw.rfind(b"\n") + 1]
            with self.path.open("r+b") as fh:
                fh.truncate(len(raw))
        lines = raw.decode("utf-8").splitlines()
        if not lines:
            return {}
        try:
            header = json.loads(lines[0])
        except json.JSONDecodeError:
            header = {}
        if header.get("format") != STORE_FORMAT:
            raise ValueError(f"{self.path} is not a marl-evo chunk store; use another output folder or delete it")
        if self.fingerprint is not None and header.get("fingerprint") != self.fingerprint:
            raise ValueError(
                f"{self.path} holds chunks computed with other settings (fingerprint {header.get('fingerprint')}, "
                f"this run {self.fingerprint}); use another output folder, or delete the file to start afresh"
            )
        done: dict[str, Any] = {}
        for line in lines[1:]:
            try:
                item = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[str(item["key"])] = item["result"]
        return done

    def save(self, key: str, result: Any) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", encoding="utf-8") as fh:
            if new:
                fh.write(json.dumps({"format": STORE_FORMAT, "fingerprint": self.fingerprint}) + "\n")
            fh.write(json.dumps({"key": key, "result": result}, separators=(",", ":")) + "\n")
            fh.flush()
            os.fsync(fh.fileno())


def _init_worker() -> None:
    """One torch and one numba thread per worker: set before they are imported (a fresh spawned
    process), or at run time where they already are (a forked one)."""
    import sys

    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    if "numba" not in sys.modules:
        # numba reads this once; changing it after its threads started raises, so only before import
        os.environ["NUMBA_NUM_THREADS"] = "1"
    if "torch" in sys.modules or "numba" in sys.modules:
        limit_threads(1)


def _call(fn: Callable[[Any], Any], task: Any) -> Any:
    _init_worker()
    return fn(task)


def run_chunks(
    fn: Callable[[Any], Any],
    tasks: Mapping[str, Any],
    *,
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    store: ChunkStore | None = None,
    retries: int = 3,
    weights: Mapping[str, float] | None = None,
    progress: bool = False,
    desc: str = "chunks",
    unit: str = "chunk",
    start_method: str | None = None,
) -> dict[str, Any]:
    """``{key: fn(tasks[key])}`` in the order of ``tasks``; see the module docstring.

    ``workers``: processes (local; default: the CPU count; 0 = in this process) or CPUs of a local Ray
    cluster. ``weights`` (e.g. episodes per chunk) size the progress bar; ``progress`` shows it (tqdm).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor {executor!r}: expected one of {list(EXECUTORS)}")
    if workers is None:
        workers = os.cpu_count() or 1
    if not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers = {workers!r}: expected a non-negative integer")
    if executor == "ray" and workers == 0:
        workers = os.cpu_count() or 1
    if not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries = {retries!r}: expected a non-negative integer")
    keys = [str(k) for k in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("chunk keys must be distinct")
    tasks = {str(k): v for k, v in tasks.items()}
    results: dict[str, Any] = {}
    if store is not None:
        saved = store.load()
        results.update({k: v for k, v in saved.items() if k in tasks})
    pending = [k for k in keys if k not in results]
    weight = {k: weights[k] if weights is not None else 1 for k in keys}
    bar = progress_bar(progress, sum(weight.values()), sum(weight[k] for k in results), desc, unit)

    def finish(key: str, result: Any) -> None:
        if key in results:  # never count a chunk twice
            return
        results[key] = result
        if store is not None:
            store.save(key, result)
        bar.update(weight[key])

    try:
        if pending:
            if executor == "ray":
                _run_ray(fn, tasks, pending, finish, workers, address, retries)
            elif workers == 0:
                _run_inline(fn, tasks, pending, finish, retries)
            else:
                _run_pool(fn, tasks, pending, finish, workers, retries, start_method)
    finally:
        bar.close()
    return {k: results[k] for k in keys}


def _fail(key: str, error: BaseException, tries: int) -> ChunkError:
    return ChunkError(f"chunk {key!r} failed on all {tries} tries; last error: {type(error).__name__}: {error}")


def _run_inline(fn, tasks, pending, finish, retries) -> None:
    for key in pending:
        for attempt in range(retries + 1):
            try:
                result = fn(tasks[key])
            except Exception as exc:  # a failing chunk: try again, then give up with its key
                if attempt == retries:
                    raise _fail(key, exc, retries + 1) from exc
                continue
            finish(key, result)
            break


def process_pool(workers: int, start_method: str | None = None):
    """A `ProcessPoolExecutor` whose workers run one torch and one numba thread each. By default its
    workers fork from a fork server that has imported the package once (quick to start, and safe next
    to torch's threads); "spawn" where there is no fork server."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    if start_method is None:
        start_method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(start_method)
    if start_method == "forkserver":
        context.set_forkserver_preload(["marl_evo.evaluation.plan"])
    return ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_worker)


def _run_pool(fn, tasks, pending, finish, workers, retries, start_method) -> None:
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    queue = list(pending)
    attempts = {k: 0 for k in pending}
    pool = process_pool(workers, start_method)
    in_flight: dict[Any, str] = {}
    idle_rebuilds = 0  # pools that broke with no chunk to charge it to (guards against a loop)
    charged = 0

    def charge(key: str, exc: BaseException) -> None:
        nonlocal charged
        charged += 1
        attempts[key] += 1
        if attempts[key] > retries:
            raise _fail(key, exc, attempts[key]) from exc
        queue.insert(0, key)

    try:
        while queue or in_flight:
            broken = False
            charged = 0
            while queue and len(in_flight) < workers:
                try:
                    future = pool.submit(fn, tasks[queue[0]])
                except BrokenProcessPool:  # a worker died since the last wait
                    broken = True
                    break
                in_flight[future] = queue.pop(0)
            if not broken:
                done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
                for future in done:
                    key = in_flight.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool as exc:  # a worker died: every chunk in flight is lost
                        broken = True
                        charge(key, exc)
                    except Exception as exc:  # noqa: BLE001 - any failure of a chunk is retried
                        charge(key, exc)
                    else:
                        finish(key, result)
                        idle_rebuilds = 0
            if broken:
                for future, key in list(in_flight.items()):  # the rest of the broken pool's chunks
                    in_flight.pop(future)
                    charge(key, RuntimeError("worker process died"))
                if not charged:
                    idle_rebuilds += 1
                    if idle_rebuilds > retries + 1:
                        raise ChunkError(f"the process pool broke {idle_rebuilds} times without finishing a chunk")
                pool.shutdown(wait=True, cancel_futures=True)
                pool = process_pool(workers, start_method)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def import_ray():
    try:
        import ray
    except ImportError:
        raise ValueError(
            "--executor ray needs Ray, an optional extra: pip install \"marl-evo[ray]\" (or \"ray[default]>=2.9\")"
        ) from None
    return ray


def _run_ray(fn, tasks, pending, finish, workers, address, retries) -> None:
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=retries)(_call)  # max_retries: worker deaths
        fn_ref = ray.put(fn)
        attempts = {k: 0 for k in pending}
        refs = {remote.remote(fn_ref, tasks[k]): k for k in pending}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                key = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # the chunk raised, or Ray gave up on its worker
                    attempts[key] += 1
                    if attempts[key] > retries:
                        raise _fail(key, exc, attempts[key]) from exc
                    refs[remote.remote(fn_ref, tasks[key])] = key
                else:
                    finish(key, result)
    finally:
        if started:
            ray.shutdown()


class _NoBar:
    def update(self, n: float) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(show: bool, total: float, initial: float, desc: str, unit: str):
    """A tqdm bar (``update(n)``, ``close()``), or one that shows nothing when ``show`` is false."""
    if not show:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit=unit, dynamic_ncols=True, smoothing=0.1)
