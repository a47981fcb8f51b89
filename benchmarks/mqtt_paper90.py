"""The paper's 90 trials in process and over MQTT (lockstep, a real Mosquitto): same Table I?

Each trial runs twice from the same seeds — once with `run_closed_loop` and a mower from
`make_simulated_mower(pose, reality, trial.seed)`, once with a `LockstepRig` whose mower node
builds the same mower on the far side of the broker — and the final poses are compared bit
for bit. Readings are the installed camera's perfect readings (`TruthReader`, seed =
trial seed) under the `default` reality model; the camera mounting error is drawn once per
run from `np.random.default_rng([run_seed, 9])`. The policy is the P-controller baseline,
or a trained agent with `--agent`.

    .venv/bin/python benchmarks/mqtt_paper90.py --json results/benchmarks/mqtt_paper90.json
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from mowerlib.baselines import PController
from mowerlib.control import ControlLoop, TruthReader, run_closed_loop
from mowerlib.evaluate import TrialResult, paper90_trials, success_rate, table1
from mowerlib.geometry import GeometryConfig
from mowerlib.mqtt import LockstepRig, make_simulated_mower
from mowerlib.reality import load_reality, mounted_camera
from mowerlib.results import write_json_atomic
from mowerlib.sim import DockingConfig

ENDS = {"observed_y": "docked", "max_steps": "time_limit"}


def trial_result(trial, outcome) -> TrialResult:
    x, y, th = outcome.final_pose
    return TrialResult(trial, x, y, math.degrees(th), outcome.steps,
                       ENDS.get(outcome.reason, "failed"))  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agent", default=None, help="agent checkpoint (default: P-controller)")
    parser.add_argument("--reality", default="default")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default="results/benchmarks/mqtt_paper90.json")
    args = parser.parse_args()

    if args.agent:
        from mowerlib.agent import Policy

        policy = Policy.load(args.agent)
        actions = policy.action_table
    else:
        actions = DockingConfig().action_array
        policy = PController(actions)
    reality = load_reality(args.reality)
    camera = mounted_camera(GeometryConfig(), reality, np.random.default_rng([args.seed, 9]))
    trials = paper90_trials(args.seed)

    def one(trial, rig=None):
        pose = (trial.start_x_m, trial.start_y_m, math.radians(trial.start_theta_deg))
        loop = ControlLoop(policy, actions)
        truth = TruthReader(camera, reality, seed=trial.seed)
        if rig is None:
            return run_closed_loop(loop, make_simulated_mower(pose, reality, trial.seed),
                                   truth=truth)  # fmt: skip
        return rig.run(loop, pose, reality, trial.seed, truth=truth)

    t0 = time.perf_counter()
    inproc = [one(t) for t in trials]
    t_inproc = time.perf_counter() - t0
    t0 = time.perf_counter()
    with LockstepRig(mower_id="paper90") as rig:
        mqtt = [one(t, rig) for t in trials]
    t_mqtt = time.perf_counter() - t0

    identical = [a.final_pose == b.final_pose and a.trajectory == b.trajectory
                 and a.steps == b.steps and a.reason == b.reason
                 for a, b in zip(inproc, mqtt, strict=True)]  # fmt: skip
    res_in = [trial_result(t, o) for t, o in zip(trials, inproc, strict=True)]
    res_mq = [trial_result(t, o) for t, o in zip(trials, mqtt, strict=True)]
    steps = sum(o.steps for o in mqtt)
    results = {
        "what": "paper90 in process vs over MQTT (lockstep, real Mosquitto), same seeds",
        "command": "python benchmarks/mqtt_paper90.py " + " ".join(sys.argv[1:]),
        "policy": args.agent or "p-controller",
        "reality": args.reality,
        "readings": "TruthReader (installed camera, perfect readings)",
        "n_trials": len(trials),
        "identical_trials": int(sum(identical)),
        "table1_identical": table1(res_in) == table1(res_mq),
        "table1_inproc": table1(res_in),
        "table1_mqtt": table1(res_mq),
        "success_rate_inproc": success_rate(res_in),
        "success_rate_mqtt": success_rate(res_mq),
        "loop_steps": steps,
        "wall_clock_inproc_s": t_inproc,
        "wall_clock_mqtt_s": t_mqtt,
        "mqtt_round_trip_ms_per_step": 1e3 * t_mqtt / steps,
    }
    write_json_atomic(args.json, results)
    print(f"{sum(identical)}/{len(trials)} trials identical; Table I identical: "
          f"{results['table1_identical']}; success {results['success_rate_mqtt']:.0%}; "
          f"MQTT {t_mqtt:.1f} s ({results['mqtt_round_trip_ms_per_step']:.2f} ms/step), "
          f"in process {t_inproc:.1f} s")  # fmt: skip
    print(f"wrote {args.json}")
    return 0 if all(identical) else 1


if __name__ == "__main__":
    raise SystemExit(main())
