"""The paper's 90 trials in process and over MQTT (lockstep, a real Mosquitto): same Table I?

Both runs are `mowerlib.evaluate.run_protocol(..., runner="loop")` with the same protocol,
seeds and `LoopSetup`, differing only in the transport: `"inproc"` drives a `SimulatedMower`
in this process, `"mqtt"` a lockstep mower node on the far side of a private Mosquitto that
builds the same mower. Readings are the installed camera's perfect readings (no detector)
under the reality model (`default`); the loop is evaluate's (`ControlConfig` with the
reality's latency assumed, as notebook 03). Trials are compared row for row (final pose bit
for bit, steps, end). The policy is the P-controller baseline, or a trained agent with
`--agent`.

    .venv/bin/python benchmarks/mqtt_paper90.py --json results/benchmarks/mqtt_paper90.json
"""

from __future__ import annotations

import argparse
import sys
import time

from mowerlib.baselines import PController
from mowerlib.control import ControlConfig
from mowerlib.evaluate import LoopSetup, run_protocol, success_rate, table1
from mowerlib.reality import load_reality
from mowerlib.results import write_json_atomic
from mowerlib.sim import DockingConfig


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
        docking = policy.docking_config
    else:
        docking = DockingConfig()
        policy = PController(docking.action_array)
    reality = load_reality(args.reality)
    control = ControlConfig(assumed_latency_steps=reality.latency_steps)
    runs, seconds = {}, {}
    for transport in ("inproc", "mqtt"):
        setup = LoopSetup(detector=None, reality=reality, control=control, transport=transport)
        t0 = time.perf_counter()
        runs[transport] = run_protocol(policy, "paper90", seed=args.seed, docking_config=docking,
                                       runner="loop", setup=setup)  # fmt: skip
        seconds[transport] = time.perf_counter() - t0

    inproc, mqtt = runs["inproc"], runs["mqtt"]
    identical = [a.row() == b.row() for a, b in zip(inproc, mqtt, strict=True)]
    steps = sum(r.steps + 1 for r in mqtt)  # frames the loop saw (the last decided the stop)
    results = {
        "what": "paper90 in process vs over MQTT (lockstep, real Mosquitto), same seeds",
        "command": "python benchmarks/mqtt_paper90.py " + " ".join(sys.argv[1:]),
        "policy": args.agent or "p-controller",
        "reality": args.reality,
        "readings": "perfect (the installed camera's TruthReader), evaluate's loop runner",
        "n_trials": len(inproc),
        "identical_trials": int(sum(identical)),
        "table1_identical": table1(inproc) == table1(mqtt),
        "table1_inproc": table1(inproc),
        "table1_mqtt": table1(mqtt),
        "success_rate_inproc": success_rate(inproc),
        "success_rate_mqtt": success_rate(mqtt),
        "loop_steps": steps,
        "wall_clock_inproc_s": seconds["inproc"],
        "wall_clock_mqtt_s": seconds["mqtt"],
        "mqtt_round_trip_ms_per_step": 1e3 * seconds["mqtt"] / steps,
    }
    write_json_atomic(args.json, results)
    print(f"{sum(identical)}/{len(inproc)} trials identical; Table I identical: "
          f"{results['table1_identical']}; success {results['success_rate_mqtt']:.0%}; "
          f"MQTT {seconds['mqtt']:.1f} s ({results['mqtt_round_trip_ms_per_step']:.2f} ms/step), "
          f"in process {seconds['inproc']:.1f} s")  # fmt: skip
    print(f"wrote {args.json}")
    return 0 if all(identical) else 1


if __name__ == "__main__":
    raise SystemExit(main())
