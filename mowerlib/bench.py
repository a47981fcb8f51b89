"""Throughput benchmarks (`mowerlib bench sim`): figures to report, never timed tests."""

from __future__ import annotations

import os
import platform
import time

import numpy as np

__all__ = ["bench_sim", "pin_to_one_core", "torch_machine_info"]


def torch_machine_info(**extra) -> dict:
    """The machine a training benchmark ran on (CPUs, platform, Python, torch and its thread
    count), plus `extra` entries (e.g. other library versions), for its JSON record."""
    import torch

    return {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        **extra,
    }


def pin_to_one_core() -> tuple[int | None, set[int] | None]:
    """Restrict this process to one CPU (the issue's "on one core").

    Returns (the CPU, the previous affinity to restore), or (None, None) where unsupported.
    """
    if not hasattr(os, "sched_setaffinity"):
        return None, None
    previous = os.sched_getaffinity(0)
    cpu = sorted(previous)[-1]
    os.sched_setaffinity(0, {cpu})
    return cpu, previous


def _rate(fn, count: int, repeats: int = 3) -> float:
    """Best of `repeats` timings of fn() that performs `count` units: units per second."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return count / best


def bench_sim(seconds_scale: float = 1.0, seed: int = 0) -> dict:
    """Single-env steps/s, vector-env env-steps/s at 1, 64 and 1024 envs, sim render fps.

    Pinned to one core while it runs (the process's affinity is restored afterwards).
    """
    cpu, previous_affinity = pin_to_one_core()
    try:
        return _bench_sim(seconds_scale, seed, cpu)
    finally:
        if previous_affinity is not None:
            os.sched_setaffinity(0, previous_affinity)


def _bench_sim(seconds_scale: float, seed: int, cpu: int | None) -> dict:
    from mowerlib.sim import MowerDockingEnv, MowerDockingVectorEnv

    rng = np.random.default_rng(seed)
    results: dict = {}

    env = MowerDockingEnv()
    n_actions = env.action_space.n
    n_single = int(60_000 * seconds_scale)
    actions = rng.integers(0, n_actions, size=n_single).tolist()
    env.reset(seed=seed)

    def run_single() -> None:
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, _, _ = step(a)
            if terminated:
                reset()

    results["single_env_steps_per_s"] = _rate(run_single, n_single)

    results["vector_env_steps_per_s"] = {}
    for num_envs in (1, 64, 1024):
        venv = MowerDockingVectorEnv(num_envs=num_envs)
        venv.reset(seed=seed)
        budget = 300_000 if num_envs > 1 else 20_000  # env-steps per timing
        n_steps = max(50, int(budget * seconds_scale / num_envs))
        batch = rng.integers(0, n_actions, size=(n_steps, num_envs))

        def run_vector(venv=venv, batch=batch) -> None:
            for a in batch:
                venv.step(a)

        results["vector_env_steps_per_s"][str(num_envs)] = _rate(run_vector, n_steps * num_envs)

    renderer = env.renderer
    n_frames = int(40_000 * seconds_scale)
    low, high = env.config.start_low_high()
    poses = rng.uniform(low, high, size=(n_frames, 3)).tolist()
    out = np.empty((env.geometry.config.image_height, env.geometry.config.image_width, 3), np.uint8)

    def run_render() -> None:
        render = renderer.render
        for x, y, th in poses:
            render(x, y, th, out=out)

    results["render_fps"] = _rate(run_render, n_frames)
    results["render_resolution"] = [
        env.geometry.config.image_width,
        env.geometry.config.image_height,
    ]
    results["machine"] = {
        "cpu_pinned": cpu,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "processor": platform.processor() or platform.machine(),
    }
    return results
