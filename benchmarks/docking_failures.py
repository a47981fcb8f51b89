"""The docking behaviour's failed trials, traced: for each start of `random-wide` that did not
end charging, its error code and, per frame, the mower's true pose, the detector's readings
and the frame's mean brightness (0-255) — what `docking_behaviour.py` summarises as counts.

    python benchmarks/docking_failures.py --seed 11 --light dusk \
        --json results/benchmarks/docking_failures_dusk_seed11.json

Validation seeds (11-13) for looking; the benchmark's seed 21 is the report's.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from mowerlib.agent import Policy
from mowerlib.control import ControlConfig, ControlLoop
from mowerlib.control.behaviour import BehaviourConfig, DockingBehaviour
from mowerlib.detect.infer import MarkerDetector
from mowerlib.evaluate.docking import run_docking_trials
from mowerlib.evaluate.protocols import protocol_trials
from mowerlib.evaluate.runners import LoopSetup, installed_camera, loop_sensor
from mowerlib.evaluate.setup import trial_dynamics
from mowerlib.reality import REALITY_PRESETS, SimulatedMower, placed_start
from mowerlib.results import write_json_atomic


def trace(policy, setup: LoopSetup, seed: int, trial) -> tuple[list[tuple], object]:
    """One trial of the behaviour again, in process, with every frame's truth and reading."""
    docking = policy.docking_config
    installed, geometry, training = installed_camera(setup, docking.geometry, seed)
    control = dataclasses.replace(setup.control, dt_s=docking.dt_s)
    loop = ControlLoop(policy, docking.action_array, geometry, setup.detector, control, training)
    mower = SimulatedMower(placed_start(trial, setup.reality), setup.reality, docking.dt_s,
                           np.random.default_rng(trial.seed),
                           dynamics=trial_dynamics(setup, trial.seed))  # fmt: skip
    sensor = loop_sensor(setup, installed, trial.seed)
    frames: list[tuple] = []
    observe, read = sensor.observe, loop.reader

    def observing(pose):
        frames.append([tuple(float(p) for p in pose)])
        return observe(pose)

    def reading(frame):
        readings = read(frame)
        frames[-1] += [np.asarray(readings, dtype=float).reshape(-1), float(np.mean(frame))]
        return readings

    sensor.observe, loop.reader = observing, reading
    result = DockingBehaviour(loop, BehaviourConfig(dt_s=docking.dt_s)).dock(mower, sensor)
    return frames, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--light", default="dusk")
    parser.add_argument("--agent", default="results/agent.pt")
    parser.add_argument("--detector", default="results/detector-field.pt")
    parser.add_argument("--json", default=None, help="write the counts and each failed "
                        "start's frames here (paths as given, relative to the repository)")
    args = parser.parse_args()
    policy = Policy.load(args.agent)
    reality = REALITY_PRESETS["default"]
    control = ControlConfig(assumed_latency_steps=reality.latency_steps)
    setup = LoopSetup(detector=MarkerDetector.load(args.detector), reality=reality,
                      light=args.light, control=control)  # fmt: skip
    starts = protocol_trials("random-wide", args.seed, args.n)
    docking = policy.docking_config
    trials = run_docking_trials(policy, "random-wide", seed=args.seed, docking=docking,
                                setup=setup, n_trials=args.n)  # fmt: skip
    failed = [(t, d) for t, d in zip(starts, trials, strict=True) if not d.charged]
    print(f"{args.n - len(failed)} of {args.n} charged ({args.light}, seed {args.seed})")
    record = {"command": " ".join(["python", "benchmarks/docking_failures.py", *sys.argv[1:]]),
              "agent": args.agent, "detector": args.detector, "light": args.light,
              "seed": args.seed, "n": args.n, "charged": args.n - len(failed),
              "error_codes": {}, "failed": []}  # fmt: skip
    for start, d in failed:
        frames, result = trace(policy, setup, args.seed, start)
        seen = [f for f in frames if len(f) == 3]
        brightness = [f[2] for f in seen]
        print(f"\nstart {start.index} (X {start.start_x_m:+.3f} m, Y {start.start_y_m:+.3f} m, "
              f"θ {start.start_theta_deg:+.1f}°): {d.error_code} after {d.retries} retries, "
              f"{result.detail}; {len(seen)} frames, mean brightness {np.mean(brightness):.1f} "
              f"(min {np.min(brightness):.1f}, max {np.max(brightness):.1f})")  # fmt: skip
        record["error_codes"][d.error_code] = record["error_codes"].get(d.error_code, 0) + 1
        record["failed"].append({
            "index": start.index, "start": [start.start_x_m, start.start_y_m,
                                            start.start_theta_deg],
            "error_code": d.error_code, "retries": d.retries, "detail": result.detail,
            "frames": len(seen), "brightness": {"mean": float(np.mean(brightness)),
                                                "min": float(np.min(brightness)),
                                                "max": float(np.max(brightness))},
            "trace": [{"pose": [pose[0], pose[1], math.degrees(pose[2])],
                       "readings": [None if math.isnan(r) else float(r) for r in readings],
                       "brightness": light} for pose, readings, light in seen],
        })  # fmt: skip
        for pose, readings, light in seen:
            print(f"  true X {pose[0]:+.3f} Y {pose[1]:+.3f} θ {math.degrees(pose[2]):+6.1f}°"
                  f"  read {np.array2string(readings, precision=3)}  brightness {light:.1f}")
    if args.json:
        write_json_atomic(args.json, record)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
