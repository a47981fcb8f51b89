"""Trials of the docking behaviour (`mowerlib evaluate --behaviour dock`): Table I of where
the mower came to rest, and beside it how often charging started, after how many retries
and how long it took.

Each trial is the closed-loop runner's trial (the same installed camera, sensor, reality
model and plant) with `DockingBehaviour.dock` around the loop: the charging contact of the
simulated station (`ChargingContact`) decides whether a docking counts, and a miss is
retried from the staging pose. `summary.json` gains `charging_rate`, `charging_rate_first`
(without retries), `retries_mean`, `time_to_charge_s` (mean over the charged trials) and
the error codes (`camera_moved`: the behaviour's camera check found the camera and the
charging contact disagreeing, see `DockingBehaviour.camera_check`); `docking.csv` has one
row per trial. `charged` is the contact closing, with or without `camera_moved`.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import os
from pathlib import Path

import numpy as np

from mowerlib.control import ControlLoop
from mowerlib.control.behaviour import ERROR_CODES, BehaviourConfig, DockingBehaviour
from mowerlib.core import MAX_EPISODE_STEPS, DockingConfig
from mowerlib.evaluate.metrics import TrialResult, success_rate, table1
from mowerlib.evaluate.pool import run_in_workers, worker_count
from mowerlib.evaluate.protocols import protocol_trials
from mowerlib.evaluate.runners import LoopSetup, installed_camera, loop_sensor
from mowerlib.evaluate.setup import trial_dynamics
from mowerlib.evaluate.writers import describe_setup, write_results
from mowerlib.reality import SimulatedMower, placed_start

__all__ = ["run_docking_trials", "docking_stats", "summarize_docking"]

AT_THE_LINE = ("none", "failed_to_charge", "camera_moved")  # codes of a trial that ended there


@dataclasses.dataclass(frozen=True)
class DockingTrial:
    result: TrialResult
    charged: bool
    error_code: str
    retries: int
    elapsed_s: float


def run_docking_trials(policy, protocol: str = "paper90", *, seed: int = 0,
                       docking: DockingConfig | None = None, setup: LoopSetup | None = None,
                       n_trials: int | None = None, behaviour: BehaviourConfig | None = None,
                       max_steps: int = MAX_EPISODE_STEPS) -> list[DockingTrial]:  # fmt: skip
    """The behaviour in process on every trial of `protocol` (`transport` must be inproc),
    spread over `worker_count` processes as the loop runner's trials are (each trial is
    seeded by itself: the same trials, bit for bit, in one process)."""
    docking = docking or DockingConfig()
    setup = setup or LoopSetup()
    if setup.transport != "inproc":
        raise ValueError("the docking behaviour runs in process here; over MQTT it is "
                         "`mowerlib dock --serve`")  # fmt: skip
    behaviour = behaviour or BehaviourConfig(dt_s=docking.dt_s)
    trials = protocol_trials(protocol, seed, n_trials)
    runner = functools.partial(_dock_trials, behaviour=behaviour)
    workers = worker_count(setup, len(trials), policy)
    if workers > 1:
        return run_in_workers(runner, workers, policy, trials, docking, max_steps, setup, seed)
    return runner(policy, trials, docking, max_steps, setup, seed)


def _dock_trials(policy, trials, docking: DockingConfig, max_steps: int, setup: LoopSetup,
                 run_seed: int, *, behaviour: BehaviourConfig) -> list[DockingTrial]:  # fmt: skip
    """`trials` one after another in this process (a worker's chunk, or all of them)."""
    detector = setup.detector
    if isinstance(detector, str | os.PathLike):
        from mowerlib.detect.infer import MarkerDetector

        detector = MarkerDetector.load(detector)
    installed, geometry, training = installed_camera(setup, docking.geometry, run_seed)
    control = dataclasses.replace(setup.control, max_steps=max_steps, dt_s=docking.dt_s)
    target_y = float(geometry.target_pose[1])
    out = []
    for t in trials:
        loop = ControlLoop(policy, docking.action_array, geometry, detector, control, training)
        mower = SimulatedMower(placed_start(t, setup.reality), setup.reality, docking.dt_s,
                               np.random.default_rng(t.seed),
                               dynamics=trial_dynamics(setup, t.seed))  # fmt: skip
        r = DockingBehaviour(loop, behaviour).dock(mower, loop_sensor(setup, installed, t.seed))
        x, y, th = r.final_pose
        end = "docked" if r.error_code in AT_THE_LINE else "failed"
        steps = int(round(r.elapsed_s / docking.dt_s))
        out.append(DockingTrial(TrialResult(t, x, y, math.degrees(th), steps, end, target_y),
                                r.charging, r.error_code, r.retries, r.elapsed_s))
    return out


def docking_stats(trials: list[DockingTrial]) -> dict:
    charged = [d for d in trials if d.charged]
    return {
        "charging_rate": len(charged) / len(trials),
        "charging_rate_first": sum(d.charged and d.retries == 0 for d in trials) / len(trials),
        "retries_mean": float(np.mean([d.retries for d in trials])),
        "retries_max": int(max(d.retries for d in trials)),
        "time_to_charge_s": float(np.mean([d.elapsed_s for d in charged])) if charged else None,
        "error_codes": {code: sum(d.error_code == code for d in trials) for code in ERROR_CODES
                        if any(d.error_code == code for d in trials)},
    }  # fmt: skip


def summarize_docking(trials: list[DockingTrial], protocol: str,
                      out_dir: str | os.PathLike | None, *, seed: int, setup: LoopSetup,
                      behaviour: BehaviourConfig, extra: dict | None = None) -> dict:  # fmt: skip
    """The summary of docking `trials`; with `out_dir` also trials.csv, table1.csv,
    docking.csv and summary.json."""
    results = [d.result for d in trials]
    info = {"protocol": protocol, "seed": seed, "runner": "behaviour:dock",
            "setup": describe_setup(setup), "behaviour": dataclasses.asdict(behaviour),
            **docking_stats(trials), **(extra or {})}  # fmt: skip
    if out_dir is None:
        return {"success_rate": success_rate(results), "n_trials": len(results),
                "table1": table1(results), **info}  # fmt: skip
    summary = write_results(results, out_dir, info)
    with open(Path(out_dir) / "docking.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["trial", "charged", "error_code", "retries", "elapsed_s"])
        for i, d in enumerate(trials):
            writer.writerow([i, int(d.charged), d.error_code, d.retries, f"{d.elapsed_s:.1f}"])
    assert summary["success_rate"] == success_rate(results) and "table1" in summary
    return {**summary, "table1": table1(results)}
