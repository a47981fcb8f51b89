"""Trials spread over worker processes (`mowerlib.evaluate.pool`) and stepped together are
the trials run one at a time in one process, bit for bit: the kinematic world and MuJoCo."""

import dataclasses
import os
import signal
import time

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, before MuJoCo loads

from mowerlib.evaluate import run
from mowerlib.evaluate.pool import MIN_TRIALS_PER_WORKER, worker_count
from mowerlib.evaluate.setup import LoopSetup
from mowerlib.evaluate.worlds import make_world

AGENT = "results/agent.pt"


def _rows(ev):
    return [r.row() for r in ev.trials]


def test_kinematic_trials_over_two_workers_equal_one_at_a_time():
    world = make_world("kinematic", reality="default", workers=2)
    pooled = run("random", world, AGENT, seed=3, n_trials=16)
    serial = run("random", dataclasses.replace(world, runner="loop-serial"), AGENT, seed=3,
                 n_trials=16)  # fmt: skip
    assert len(pooled.trials) == 16
    assert _rows(pooled) == _rows(serial)
    assert [r.trial.index for r in pooled.trials] == list(range(16))  # in trial order


def test_mujoco_trials_over_two_workers_equal_one_at_a_time():
    pytest.importorskip("mujoco")
    world = make_world("mujoco", detector="results/detector-mujoco.pt", workers=2)
    assert world.setup.workers == 2
    pooled = run("random", world, AGENT, seed=5, n_trials=4)
    serial = run("random", dataclasses.replace(world, runner="mujoco-serial"), AGENT, seed=5,
                 n_trials=4)  # fmt: skip
    assert _rows(pooled) == _rows(serial)
    assert len({r["final_x_m"] for r in _rows(pooled)}) == 4  # four distinct trials


def test_worker_count_rules():
    cpus = len(os.sched_getaffinity(0))
    auto = LoopSetup()
    assert worker_count(auto, 90, "a policy") == min(cpus, 90 // MIN_TRIALS_PER_WORKER)
    assert worker_count(auto, MIN_TRIALS_PER_WORKER - 1, "a policy") == 1
    assert worker_count(auto, 90, lambda obs: 0) == 1  # a lambda does not pickle: here
    assert worker_count(LoopSetup(transport="mqtt", workers=2), 90, "p") == 1
    assert worker_count(LoopSetup(workers=3), 2, "p") == 2  # no more workers than trials
    with pytest.raises(ValueError, match="workers must be at least 1.*got 0"):
        worker_count(LoopSetup(workers=0), 90, "p")
    with pytest.raises(ValueError, match="workers=2 needs a policy that pickles"):
        worker_count(LoopSetup(workers=2), 90, lambda obs: 0)


def test_the_training_world_refuses_workers():
    with pytest.raises(ValueError, match="world 'training' takes no workers"):
        make_world("training", workers=2)


def test_inside_a_ray_task_the_trials_use_the_cpus_ray_gave_it(monkeypatch):
    """A sweep's task holds one CPU of Ray's and runs beside others: its trials stay in its
    process rather than spawning a worker per CPU of the machine (the driver keeps them)."""
    import sys
    import types

    from mowerlib.evaluate.pool import usable_cpus

    def fake_ray(mode, cpus):
        context = types.SimpleNamespace(worker=types.SimpleNamespace(mode=mode),
                                        get_assigned_resources=lambda: {"CPU": cpus})  # fmt: skip
        return types.SimpleNamespace(is_initialized=lambda: True, WORKER_MODE=1,
                                     get_runtime_context=lambda: context)  # fmt: skip

    cpus = len(os.sched_getaffinity(0))
    monkeypatch.setitem(sys.modules, "ray", fake_ray(mode=1, cpus=1.0))
    assert usable_cpus() == 1 and worker_count(LoopSetup(), 90, "a policy") == 1
    monkeypatch.setitem(sys.modules, "ray", fake_ray(mode=1, cpus=2.0))
    assert usable_cpus() == 2
    monkeypatch.setitem(sys.modules, "ray", fake_ray(mode=0, cpus=1.0))  # the driver
    assert usable_cpus() == cpus


class _Raises:
    """A policy that pickles and fails in the worker."""

    def act(self, obs):
        raise RuntimeError("policy broke in the worker")


def test_the_workers_are_kept_between_runs_and_renewed_when_mowerlib_changes(monkeypatch):
    from mowerlib.evaluate import pool

    pool.shutdown_workers()
    world = make_world("kinematic", reality="default", workers=2)
    first = run("random", world, AGENT, seed=3, n_trials=6)
    pids = pool.worker_pids()
    assert len(pids) == 2 and os.getpid() not in pids
    for pid in pids:  # Jupyter's interrupt reaches the kernel's whole process group
        os.kill(pid, signal.SIGINT)
    again = run("random", world, AGENT, seed=3, n_trials=6)
    assert pool.worker_pids() == pids  # the same processes, still alive, ran the second run
    assert _rows(again) == _rows(first)
    os.kill(pids[0], signal.SIGKILL)  # a worker killed while idle: the next run starts anew
    deadline = time.monotonic() + 30
    while pool._alive() and time.monotonic() < deadline:  # until the kill has landed
        time.sleep(0.05)
    assert _rows(run("random", world, AGENT, seed=3, n_trials=6)) == _rows(first)
    pids = pool.worker_pids()
    assert len(pids) == 2 and all(os.path.exists(f"/proc/{pid}") for pid in pids)
    stamp = pool._code_stamp()
    monkeypatch.setattr(pool, "_code_stamp", lambda: stamp + 1)  # a module was edited
    run("random", world, AGENT, seed=3, n_trials=6)
    renewed = pool.worker_pids()
    assert len(renewed) == 2 and not set(renewed) & set(pids)
    with pytest.raises(RuntimeError, match="policy broke in the worker"):
        run("random", world, _Raises(), seed=3, n_trials=6)
    assert pool.worker_pids() == []  # a failed run leaves no worker behind
    pool.shutdown_workers()
    assert all(not os.path.exists(f"/proc/{pid}") for pid in renewed)
