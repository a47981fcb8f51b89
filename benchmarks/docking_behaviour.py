"""The docking behaviour on 100 random starts from the wide box, the field detector in the
loop, the default reality model: the charging rate with retries and on the first approach
(without retries), the retries, the time to charge; then undocking from each charged
docking back to the staging pose. `--light dusk` lights the frames at dusk and low sun.

    python benchmarks/docking_behaviour.py --json results/benchmarks/docking_behaviour.json
    python benchmarks/docking_behaviour.py --light dusk \
        --json results/benchmarks/docking_behaviour_dusk.json
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from mowerlib.agent import Policy
from mowerlib.control import ControlConfig, ControlLoop
from mowerlib.control.behaviour import BehaviourConfig, DockingBehaviour
from mowerlib.detect.infer import MarkerDetector
from mowerlib.evaluate.docking import docking_stats, run_docking_trials
from mowerlib.evaluate.protocols import protocol_trials
from mowerlib.evaluate.runners import LoopSetup, installed_camera, loop_sensor
from mowerlib.reality import REALITY_PRESETS, SimulatedMower
from mowerlib.results import to_jsonable, write_json_atomic


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--seed", type=int, default=21, help="random starts (not paper90)")
    parser.add_argument("--agent", default="results/agent.pt")
    parser.add_argument("--detector", default="results/detector-field.pt")
    parser.add_argument("--light", default="daytime", help="the field frames' sun elevations: "
                        "daytime (Table I's), dusk, whole-day (mowerlib.sim.daylight)")  # fmt: skip
    parser.add_argument("--json", default="results/benchmarks/docking_behaviour.json")
    args = parser.parse_args()
    policy = Policy.load(args.agent)
    docking = policy.docking_config
    reality = REALITY_PRESETS["default"]
    detector = MarkerDetector.load(args.detector)
    setup = LoopSetup(detector=detector, reality=reality, light=args.light,
                      control=ControlConfig(assumed_latency_steps=reality.latency_steps))
    t0 = time.perf_counter()
    trials = run_docking_trials(policy, "random-wide", seed=args.seed, docking=docking,
                                setup=setup, n_trials=args.n)  # fmt: skip
    stats = docking_stats(trials)
    wall = time.perf_counter() - t0
    # undock: from where each charged docking ended, back to the staging pose
    installed, geometry, training = installed_camera(setup, docking.geometry, args.seed)
    config = BehaviourConfig(dt_s=docking.dt_s)
    undock = []
    for t, d in zip(protocol_trials("random-wide", args.seed, args.n), trials, strict=True):
        if not d.charged:
            continue
        r = d.result
        pose = (r.final_x_m, r.final_y_m, math.radians(r.final_theta_deg))
        loop = ControlLoop(policy, docking.action_array, geometry, detector,
                           setup.control, training)  # fmt: skip
        mower = SimulatedMower(pose, reality, docking.dt_s, np.random.default_rng(t.seed + 1))
        u = DockingBehaviour(loop, config).undock(mower, loop_sensor(setup, installed, t.seed))
        undock.append({"success": u.success,
                       "distance_m": math.dist(u.final_pose[:2], (0.0, config.staging_y_m))})
    distances = [u["distance_m"] for u in undock]
    record = {
        "what": "docking behaviour, field detector in the loop, default reality, random-wide",
        "light": args.light,
        "command": "python benchmarks/docking_behaviour.py " + " ".join(sys.argv[1:]),
        "n": args.n, "seed": args.seed, "behaviour": to_jsonable(config.__dict__),
        **stats, "wall_clock_s": round(wall, 1),
        "undock": {"n": len(undock), "success": sum(u["success"] for u in undock),
                   "max_distance_m": max(distances) if distances else None,
                   "mean_distance_m": float(np.mean(distances)) if distances else None},
        "targets": {"charging_rate": 0.99, "undock_distance_m": 0.05},
    }  # fmt: skip
    write_json_atomic(args.json, record)
    print(f"charging {stats['charging_rate']:.1%} with retries, {stats['charging_rate_first']:.1%}"
          f" on the first approach; retries {stats['retries_mean']:.2f}/trial; undock max "
          f"{record['undock']['max_distance_m']:.3f} m; wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
