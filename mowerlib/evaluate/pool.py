"""Trials spread over worker processes: a protocol's trials cut into contiguous chunks, each
run by the same runner in a process of its own, the results put back in trial order.

Every trial is seeded by itself (its `Trial.seed`; the installed camera by the run's seed),
so a chunk's trials are those of the whole run, bit for bit (`tests/test_evaluate_pool.py`).
Workers are started with "spawn": a fresh interpreter, no OpenMP pool or EGL context
inherited from the parent (MuJoCo renders with `MUJOCO_GL`, egl by default here, in each
worker). A script that calls `run` with workers must guard its top level with
`if __name__ == "__main__":`, as every spawned pool needs.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import pickle
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

__all__ = ["MIN_TRIALS_PER_WORKER", "worker_count", "usable_cpus", "run_in_workers"]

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
    """Before a task is unpickled (which imports MuJoCo for its runner): headless GL."""
    os.environ.setdefault("MUJOCO_GL", "egl")


def _chunk(runner: Callable, policy, trials, docking, max_steps, setup, run_seed):
    return runner(policy, trials, docking, max_steps, setup, run_seed)


def run_in_workers(runner: Callable, workers: int, policy, trials, docking, max_steps, setup,
                   run_seed) -> list:  # fmt: skip
    """`runner(policy, trials, ...)` over `workers` processes (each given `setup` with
    workers=1), the results in trial order. `runner` and `policy` must pickle (a module's
    function, a policy object or its bound method)."""
    trials = list(trials)
    size = -(-len(trials) // workers)
    chunks = [trials[i : i + size] for i in range(0, len(trials), size)]
    one = dataclasses.replace(setup, workers=1)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(len(chunks), mp_context=context, initializer=_start_worker) as pool:
        futures = [pool.submit(_chunk, runner, policy, c, docking, max_steps, one, run_seed)
                   for c in chunks]  # fmt: skip
        results = [r for f in futures for r in f.result()]
    if len(results) != len(trials):
        raise RuntimeError(f"the workers returned {len(results)} trials for {len(trials)}")
    return results
