"""Comparing agent families on random starts from validation seeds (never the paper90 grid,
never the MuJoCo world): each family's per-seed checkpoints through the closed loop under the
default reality model, through the default loop and the paper's plain loop.

    python benchmarks/tuning/agents.py \
        --family "paper sim=results/multiseed/points/seed={seed}-*/agent/agent.pt" \
        --family "reality=results/sweeps/train_reality/points/seed={seed}-*/agent/agent.pt" \
        --agent-seeds 0 1 2 3 4 --json results/tuning/train_reality.json

Per family, agent seed, loop and validation seed: the success rate, Table I, and the mean
signed final heading (a bias the absolute errors hide). `--family-seeds NAME=0,1,2` gives a
family its own agent seeds; `--dynamics PRESET` (e.g. `mujoco-ranges`) draws the kinematic
plant's drive dynamics per trial from those ranges (`mowerlib.core.dynamics`). Perfect
readings by default (the agent's behaviour apart from the detector's errors); `--detector`
puts one in the loop. The default loop feeds the policy readings predicted past the latency
unless the agent was trained with the latency in its env (as `mowerlib evaluate
--latency-compensation auto`).
"""

from __future__ import annotations

import argparse
import glob
import sys
import time

import numpy as np
from _tuning import REALITY, VALIDATION_SEEDS, on_validation_starts  # benchmarks/tuning/

from mowerlib.agent import Policy
from mowerlib.control import ControlConfig
from mowerlib.core.dynamics import load_dynamics_ranges
from mowerlib.detect.infer import MarkerDetector
from mowerlib.evaluate import control_for
from mowerlib.results import write_json_atomic

CELLS = [(row, col) for row in ("max_abs", "mae", "rmse") for col in ("x_cm", "y_cm", "theta_deg")]


def loops(agent: str, latency: int) -> dict[str, ControlConfig]:
    return {"default": control_for(agent, latency), "plain": ControlConfig.plain()}


def one_checkpoint(pattern: str, seed: int) -> str:
    paths = sorted(glob.glob(pattern.format(seed=seed)))
    if len(paths) != 1:
        raise SystemExit(f"{pattern.format(seed=seed)!r} must match one checkpoint, got {paths}")
    return paths[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--family", action="append", required=True,
                        help="NAME=PATTERN, PATTERN with {seed} for the agent seed")  # fmt: skip
    parser.add_argument("--agent-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--family-seeds", action="append", default=[],
                        help="NAME=0,1,2: that family's agent seeds instead of --agent-seeds")
    parser.add_argument("--dynamics", default=None,
                        help="drive dynamics of the plant: a preset (mujoco-ranges) or JSON file")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(VALIDATION_SEEDS))
    parser.add_argument("--n", type=int, default=100, help="random starts per seed")
    parser.add_argument("--detector", default=None, help="weights; default: perfect readings")
    parser.add_argument("--json", required=True)
    args = parser.parse_args()
    families = dict(f.split("=", 1) for f in args.family)
    own_seeds = {name: [int(s) for s in seeds.split(",")]
                 for name, seeds in (f.split("=", 1) for f in args.family_seeds)}  # fmt: skip
    unknown = sorted(set(own_seeds) - set(families))
    if unknown:
        raise SystemExit(f"--family-seeds names {unknown}, not among the families "
                         f"{sorted(families)}")  # fmt: skip
    dynamics = load_dynamics_ranges(args.dynamics) if args.dynamics else None
    detector = MarkerDetector.load(args.detector) if args.detector else None
    rows = []
    for family, pattern in families.items():
        for agent_seed in own_seeds.get(family, args.agent_seeds):
            agent = one_checkpoint(pattern, agent_seed)
            policy = Policy.load(agent)
            for loop, control in loops(agent, REALITY.latency_steps).items():
                t0 = time.perf_counter()
                per_seed = on_validation_starts(policy, control, detector, args.seeds, args.n,
                                                dynamics=dynamics)  # fmt: skip
                mean = {f"{r}.{c}": float(np.mean([p["table1"][r][c] for p in per_seed]))
                        for r, c in CELLS}  # fmt: skip
                row = {"family": family, "agent_seed": agent_seed, "agent": agent, "loop": loop,
                       "compensate_latency": control.compensate_latency, "per_seed": per_seed,
                       "mean": mean,
                       "success_rate": float(np.mean([p["success_rate"] for p in per_seed])),
                       "mean_theta_deg": float(np.mean([p["mean_theta_deg"] for p in per_seed])),
                       "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
                rows.append(row)
                print(f"{family:>22} seed {agent_seed} {loop:>7}: success {row['success_rate']:.3f}"
                      f" MAE X {mean['mae.x_cm']:.2f} Y {mean['mae.y_cm']:.2f} cm θ "
                      f"{mean['mae.theta_deg']:.2f}° (mean θ {row['mean_theta_deg']:+.2f}°) max θ "
                      f"{mean['max_abs.theta_deg']:.2f}°", flush=True)
                write_json_atomic(args.json, {  # after every row: a cut-short study keeps it
                    "command": "python benchmarks/tuning/agents.py " + " ".join(sys.argv[1:]),
                    "protocol": "random", "seeds": args.seeds, "n": args.n,
                    "readings": args.detector or "perfect", "reality": "default",
                    "dynamics": args.dynamics,
                    "families": families, "rows": rows})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
