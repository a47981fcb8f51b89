"""Trials spread over worker processes: a protocol's trials cut into contiguous chunks, each
run by the same runner in a process of its own, the results put back in trial order.

Every trial is seeded by itself (its `Trial.seed`; the installed camera by the run's seed),
so a chunk's trials are those of the whole run, bit for bit (`tests/test_evaluate_pool.py`).
Workers are started with "spawn": a fresh interpreter, no OpenMP pool or EGL context
inherited from the parent (MuJoCo renders with `MUJOCO_GL`, egl by default here, in each
worker). A script that calls `run` with workers must guard its top level with
`if __name__ == "__main__":`, as every spawned pool needs. The workers are kept between runs
(`worker_pool`): a notebook's or a sweep's many runs start them once.
"""

from __future__ import annotations

import atexit
import dataclasses
import multiprocessing
import os
import pickle
import signal
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

__all__ = [
    "MIN_TRIALS_PER_WORKER",
    "worker_count",
    "usable_cpus",
    "run_in_workers",
    "worker_pool",
    "worker_pids",
    "shutdown_workers",
]

MIN_TRIALS_PER_WORKER = 8  # below this a worker's start (~2-4 s: torch, the scene) outweighs it


def worker_count(setup, n_trials: int, policy=None) -> int:
    """How many processes run `n_trials` trials: `setup.workers` when given (1: in this
    process), else one per CPU this process may use (`usable_cpus`), at most one per
    `MIN_TRIALS_PER_WORKER` trials, and 1 for a policy that does not pickle (a lambda);
    always 1 over MQTT (one lockstep rig)."""
    if setup is None or getattr(setup, "transport", "inproc") != "inproc":
        return 1
    workers = getattr(setup, "workers", None)
    if workers is not None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1 (or None: one per CPU), got {workers}")
        if workers > 1 and not _pickles(policy):
            raise ValueError(f"workers={workers} needs a policy that pickles (a module's "
                             f"function or object), got {policy!r}; use workers=1")  # fmt: skip
        return min(workers, max(n_trials, 1))
    auto = max(1, min(usable_cpus(), n_trials // MIN_TRIALS_PER_WORKER))
    return auto if auto == 1 or _pickles(policy) else 1


def usable_cpus() -> int:
    """The CPUs this process may use: inside a Ray task the CPUs Ray gave it (a sweep's task
    holds one, and its neighbours the others), else the CPUs of its affinity mask."""
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        context = ray.get_runtime_context()
        if context.worker.mode == ray.WORKER_MODE:  # a task, not the driver
            return max(1, int(context.get_assigned_resources().get("CPU", 1)))
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return cpus or 1


def _pickles(obj) -> bool:
    try:
        pickle.dumps(obj)
    except (pickle.PicklingError, AttributeError, TypeError):
        return False
    return True


def _start_worker() -> None:
    """Before a task is unpickled (which imports MuJoCo for its runner): headless GL. A kept
    worker ignores Ctrl-C (Jupyter's interrupt signals the kernel's whole process group): the
    run it serves ends its workers instead (`run_in_workers`), and an idle one lives on."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _chunk(runner: Callable, policy, trials, docking, max_steps, setup, run_seed):
    return runner(policy, trials, docking, max_steps, setup, run_seed)


def run_in_workers(runner: Callable, workers: int, policy, trials, docking, max_steps, setup,
                   run_seed) -> list:  # fmt: skip
    """`runner(policy, trials, ...)` over `workers` processes (each given `setup` with
    workers=1), the results in trial order. `runner` and `policy` must pickle (a module's
    function, a policy object or its bound method). The processes are this process's
    `worker_pool`, kept for the next run."""
    trials = list(trials)
    size = -(-len(trials) // workers)
    chunks = [trials[i : i + size] for i in range(0, len(trials), size)]
    one = dataclasses.replace(setup, workers=1)
    pool = worker_pool(len(chunks))
    try:
        futures = [pool.submit(_chunk, runner, policy, c, docking, max_steps, one, run_seed)
                   for c in chunks]  # fmt: skip
        results = [r for f in futures for r in f.result()]
    except BaseException:  # a task's error, a dead worker, Ctrl-C: no task left running
        shutdown_workers()
        raise
    if len(results) != len(trials):
        raise RuntimeError(f"the workers returned {len(results)} trials for {len(trials)}")
    return results


_POOL: dict = {}  # "pool": the executor, "workers": its size, "code": `_code_stamp()` then


def _code_stamp() -> int:
    """The newest modification time (ns) of mowerlib's source: an edited module (a
    researcher's, between two runs in one notebook) must reach the workers too."""
    root = Path(__file__).resolve().parents[1]
    return max(p.stat().st_mtime_ns for p in root.rglob("*.py"))


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """This process's pool of `workers` spawned trial workers, started on first use and kept
    for the next run: a worker's start (an interpreter, torch, mowerlib: seconds) would
    otherwise be paid again by every run, and a robustness sweep makes 46. A pool of another
    size, or one started before mowerlib's source last changed, is replaced; the workers end
    with this process, or with `shutdown_workers()`."""
    stamp = _code_stamp()
    if _POOL and (_POOL["workers"] != workers or _POOL["code"] != stamp or not _alive()):
        shutdown_workers()
    if not _POOL:
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker)
        _POOL.update(pool=pool, workers=workers, code=stamp)
    return _POOL["pool"]


def _alive() -> bool:
    """Whether the kept pool can take tasks: not broken, and none of its workers gone."""
    pool = _POOL["pool"]
    processes = (pool._processes or {}).values()
    return not getattr(pool, "_broken", False) and all(p.is_alive() for p in processes)


def worker_pids() -> list[int]:
    """The process ids of the kept workers (none before the first pooled run)."""
    if not _POOL:
        return []
    return sorted(p.pid for p in (_POOL["pool"]._processes or {}).values())


def shutdown_workers() -> None:
    """End the kept workers (they are started again by the next pooled run). A worker still
    running a task is terminated."""
    if not _POOL:
        return
    pool = _POOL.pop("pool")
    _POOL.clear()
    processes = list((pool._processes or {}).values())  # the executor offers no kill
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
        process.join(timeout=10)


atexit.register(shutdown_workers)
