"""Tuning a control-loop default on random starts from validation seeds (never the paper90
grid, never the MuJoCo world): each value of one `ControlConfig` field, the rest at their
defaults, through the closed loop with the field detector (or perfect readings) and the
default reality model, for one agent or several (agent seeds: a default must hold for the
agents the pipeline trains, not only the committed one).

    python benchmarks/tuning/loop.py --field slow_zone_m --values none 0 0.04 0.08 0.12 \
        --json results/tuning/slow_zone_m.json
    python benchmarks/tuning/loop.py --field slow_zone_m --values 0 0.04 0.08 \
        --agent "results/multiseed/points/seed=*/agent/agent.pt" --detector none \
        --json results/tuning/slow_zone_m_agents.json

`--set FIELD=VALUE` changes another field for every value (a pair of changes checked
together); `--reality-set FIELD=VALUE` changes a `RealityConfig` field of the default
reality (a study of a default's cost under harsher conditions, reported, not judged: the
rules in RULES.md judge under the default reality). `none` is Python's None (for
`slow_zone_m`: one step at the fastest speed). Per
value, agent and seed: the success rate, Table I of `--n` starts of the `random` protocol
(the paper's start box) and the mean signed final heading; the record keeps every figure and
their mean over agents and seeds, and names the protocol and the seeds, so the default's
docstring can cite it.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import sys
import time

import numpy as np
from _tuning import REALITY, VALIDATION_SEEDS, on_validation_starts  # benchmarks/tuning/

from mowerlib.agent import Policy
from mowerlib.control import ControlConfig
from mowerlib.detect.infer import MarkerDetector
from mowerlib.reality import RealityConfig
from mowerlib.results import write_json_atomic


def _value(text: str):
    if text.lower() == "none":
        return None
    try:
        number = float(text)
    except ValueError:  # a word: e.g. stop_rule's "predictive" or "paper"
        return text
    return int(number) if number.is_integer() and "." not in text else number


def _assignments(parser, flag: str, items: list[str], fields: set[str], kind: str) -> dict:
    """`FIELD=VALUE` texts as {field: value}; a malformed text or an unknown field is a usage
    error naming the known fields."""
    changes = dict(item.split("=", 1) for item in items if "=" in item)
    if len(changes) != len(items):
        parser.error(f"{flag} takes FIELD=VALUE, got {items}")
    for name in changes:
        if name not in fields:
            parser.error(f"{name!r} is not a {kind} field; the fields: {sorted(fields)}")
    return {name: _value(text) for name, text in changes.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--field", required=True, help="a ControlConfig field")
    parser.add_argument("--values", nargs="+", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(VALIDATION_SEEDS))
    parser.add_argument("--n", type=int, default=100, help="random starts per seed")
    parser.add_argument("--protocol", default="random", choices=["random", "random-wide"])
    parser.add_argument("--agent", action="append", default=None,
                        help="checkpoint or glob, repeatable (default results/agent.pt)")
    parser.add_argument("--detector", default="results/detector-field.pt",
                        help="weights, or none for perfect readings")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="another ControlConfig field changed for every value (repeatable)")
    parser.add_argument("--reality-set", action="append", default=[], metavar="FIELD=VALUE",
                        help="a RealityConfig field of the default reality changed (repeatable)")
    parser.add_argument("--json", required=True)
    args = parser.parse_args()
    fields = {f.name for f in dataclasses.fields(ControlConfig)}
    changes = _assignments(parser, "--set", args.set, fields, "ControlConfig")
    if args.field not in fields:
        parser.error(f"{args.field!r} is not a ControlConfig field; the fields: {sorted(fields)}")
    reality_changes = _assignments(parser, "--reality-set", args.reality_set,
                                   {f.name for f in dataclasses.fields(RealityConfig)},
                                   "RealityConfig")  # fmt: skip
    try:
        reality = dataclasses.replace(REALITY, **reality_changes)
    except ValueError as err:  # RealityConfig checks its ranges
        parser.error(f"--reality-set {reality_changes}: {err}")
    agents = sorted(p for pattern in (args.agent or ["results/agent.pt"])
                    for p in (glob.glob(pattern) or [pattern]))  # fmt: skip
    policies = {agent: Policy.load(agent) for agent in agents}  # loaded once for every value
    detector = None if args.detector == "none" else MarkerDetector.load(args.detector)
    base = ControlConfig(assumed_latency_steps=reality.latency_steps, **changes)
    rows = []
    for text in args.values:
        value = _value(text)
        control = dataclasses.replace(base, **{args.field: value})
        per_seed = []
        t0 = time.perf_counter()
        for agent, policy in policies.items():
            per_seed += [{"agent": agent, **f} for f in on_validation_starts(
                policy, control, detector, args.seeds, args.n, args.protocol,
                reality)]  # fmt: skip
        mean = {row: {col: float(np.mean([p["table1"][row][col] for p in per_seed]))
                      for col in ("x_cm", "y_cm", "theta_deg")}
                for row in ("max_abs", "mae", "rmse")}  # fmt: skip
        per_agent = {a: {"mae_x_cm": float(np.mean([p["table1"]["mae"]["x_cm"] for p in per_seed
                                                   if p["agent"] == a])),
                         "mae_theta_deg": float(np.mean([p["table1"]["mae"]["theta_deg"]
                                                         for p in per_seed if p["agent"] == a])),
                         "mean_theta_deg": float(np.mean([p["mean_theta_deg"] for p in per_seed
                                                          if p["agent"] == a]))}
                     for a in agents}  # fmt: skip
        rows.append({"value": value, "per_seed": per_seed, "mean_table1": mean,
                     "per_agent": per_agent,
                     "mean_success_rate": float(np.mean([p["success_rate"] for p in per_seed])),
                     "seconds": round(time.perf_counter() - t0, 1)})  # fmt: skip
        print(f"{args.field} = {value!r:>6}: success {rows[-1]['mean_success_rate']:.3f}, MAE X "
              f"{mean['mae']['x_cm']:.3f} cm, θ {mean['mae']['theta_deg']:.3f}°; max θ "
              f"{mean['max_abs']['theta_deg']:.2f}° (mean over {len(agents)} agent(s) × seeds "
              f"{args.seeds}); MAE θ per agent "
              f"{[round(v['mae_theta_deg'], 2) for v in per_agent.values()]}", flush=True)
        # after every value: a long study cut short keeps what it measured
        write_json_atomic(args.json, {
            "command": "python benchmarks/tuning/loop.py " + " ".join(sys.argv[1:]),
            "field": args.field, "protocol": args.protocol, "seeds": args.seeds, "n": args.n,
            "agents": agents, "detector": args.detector,
            "reality": {"default": reality_changes} if reality_changes else "default",
            "default": getattr(ControlConfig(), args.field), "set": changes, "rows": rows,
            "complete": len(rows) == len(args.values)})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
