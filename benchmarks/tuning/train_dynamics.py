"""Training with drive dynamics (`CurriculumConfig.train_dynamics`) against the default
curriculum, on random starts from the validation seeds (never the paper90 grid, never the
MuJoCo world), in the kinematic world whose plant has drive dynamics drawn per trial from
the same ranges (issue 26: "Chosen by your tuning rule on validation starts in the kinematic
world with randomised dynamics, the rule written before the runs").

Per agent seed, two agents are trained: `default` (the curriculum's defaults) and
`train_dynamics` (the same with `train_dynamics` = `--dynamics`, default the preset
`mujoco-ranges`: the nominal MuJoCo mower's step responses widened by a factor 2,
`mowerlib.core.dynamics.MUJOCO_RANGES`). Each agent runs `--n` starts of the `random`
protocol (the paper's start box) for each validation seed (11–13) through the default loop
(`mowerlib evaluate --latency-compensation auto`), perfect readings, the default reality,
in the kinematic world twice: with the ranges' dynamics (judged) and without (reported:
what the option costs on the ideal plant).

The rule, written before any run of this study (2026-12-23, with the script):
`train_dynamics` replaces the default (None) when, in the kinematic world with the ranges'
dynamics, over the same agent seeds (at least two),

1. its success rate (mean over agent seeds × validation seeds) is not lower;
2. its MAE θ (the same mean) is lower by more than the seed spread of MAE θ: the larger of
   the two families' standard deviations (ddof 1) over agent seeds of the per-agent MAE θ
   (each the mean over the validation seeds);
3. its MAE X is not higher by more than the seed spread of MAE X (the same definition).

The heading at the end is what breaks (issue 26), so θ must improve by more than the agents'
seed-to-seed scatter; X may not get worse beyond that scatter. The ideal-plant rows are
reported, not judged. `decide` applies the rule to a complete record and writes its verdict.

    nice -n 10 .venv/bin/python benchmarks/tuning/train_dynamics.py --seeds 0 1 2 3 4 \\
        --out results/tuning/train_dynamics.json
    nice -n 10 .venv/bin/python benchmarks/tuning/train_dynamics.py --smoke \\
        --out /tmp/train_dynamics_smoke.json

Agents are kept in `--agents` (default: beside `--out`, `<out stem>/`) and reused when there
(a cut-short study resumes); the record is written after every row. The full run (five agent
seeds: ten trainings of the full curriculum, 110–180 s each on an idle core by
results/benchmarks/agent_training.json, a little more with dynamics, whose env steps cost
twice the ideal's; then 10 × 2 × 300 trials at ~11 s of CPU per 100) is about 45 min of CPU,
1–1.5 h on the shared 2-CPU machine. `--smoke --seeds 0 1` took about 100 s.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from _tuning import VALIDATION_SEEDS  # benchmarks/tuning/

from mowerlib.agent import CurriculumConfig, train
from mowerlib.core.dynamics import describe_dynamics, load_dynamics_ranges
from mowerlib.evaluate import run
from mowerlib.results import write_json_atomic

FAMILIES = ("default", "train_dynamics")
WORLDS = ("dynamics", "ideal")  # the kinematic plant with the ranges' dynamics, without
CELLS = [(row, col) for row in ("max_abs", "mae", "rmse") for col in ("x_cm", "y_cm", "theta_deg")]
# as sweeps/smoke.yaml, and learning from 2048 transitions so the tiny agents learn at all
SMOKE = {"phase_env_steps": 4096, "num_envs": 64, "n": 10, "learning_starts": 2048}


def train_agent(path: Path, family: str, seed: int, dynamics: str, args) -> dict:
    """Train (or reuse) one agent; the training's figures. With `--default-agents`, the
    default family's agent is copied from that sweep's `seed=<seed>-*/agent/agent.pt` (the
    same curriculum defaults and seed), named with its sha256 in the record."""
    if path.exists():
        return {"reused": True}
    if family == "default" and args.default_agents:
        found = sorted(Path(args.default_agents).glob(f"seed={seed}-*/agent/agent.pt"))
        if len(found) != 1:
            raise SystemExit(f"--default-agents {args.default_agents}: expected one "
                             f"seed={seed}-*/agent/agent.pt, found {len(found)}")  # fmt: skip
        shutil.copyfile(found[0], path)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        return {"reused": True, "copied_from": str(found[0]), "sha256": digest}
    config = CurriculumConfig.for_run(seed, num_envs=args.num_envs,
                                      phase_max_env_steps=args.phase_env_steps,
                                      learning_starts=args.learning_starts,
                                      train_dynamics=dynamics if family == "train_dynamics"
                                      else None)  # fmt: skip
    wall, cpu = time.perf_counter(), time.process_time()
    result = train(path, config, progress=False)
    summary = result.curriculum.summary()
    return {"reused": False, "wall_s": round(time.perf_counter() - wall, 1),
            "cpu_s": round(time.process_time() - cpu, 1), "env_steps": summary["env_steps"],
            "updates": summary["updates"], "selected": summary["selected"]}  # fmt: skip


def judge(agent: Path, ranges, seeds, n: int, workers) -> dict:
    """The agent on `n` random starts per validation seed in the kinematic world (perfect
    readings, default reality, the default loop), with `ranges` drawn per trial (or none)."""
    per_seed = []
    t0 = time.perf_counter()
    for seed in seeds:
        ev = run("random", "kinematic", str(agent), reality="default", dynamics=ranges,
                 seed=seed, n_trials=n, workers=workers)  # fmt: skip
        theta = float(np.mean([r.final_theta_deg for r in ev.trials]))
        per_seed.append({"seed": seed, "success_rate": ev.summary["success_rate"],
                         "table1": ev.summary["table1"], "mean_theta_deg": theta})  # fmt: skip
    mean = {f"{r}.{c}": float(np.mean([p["table1"][r][c] for p in per_seed])) for r, c in CELLS}
    return {"per_seed": per_seed, "mean": mean,
            "success_rate": float(np.mean([p["success_rate"] for p in per_seed])),
            "mean_theta_deg": float(np.mean([p["mean_theta_deg"] for p in per_seed])),
            "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip


def decide(rows: list[dict], world: str = "dynamics") -> dict:
    """The rule of the module doc on the rows of `world` (both families, the same seeds)."""
    figures = {}
    for family in FAMILIES:
        mine = {r["agent_seed"]: r for r in rows if r["family"] == family and r["world"] == world}
        figures[family] = {
            "agent_seeds": sorted(mine),
            "success_rate": float(np.mean([r["success_rate"] for r in mine.values()])),
            "mae_x_cm": float(np.mean([r["mean"]["mae.x_cm"] for r in mine.values()])),
            "mae_theta_deg": float(np.mean([r["mean"]["mae.theta_deg"] for r in mine.values()])),
            "max_theta_deg": float(max(r["mean"]["max_abs.theta_deg"] for r in mine.values())),
            "sd_mae_x_cm": _sd([r["mean"]["mae.x_cm"] for r in mine.values()]),
            "sd_mae_theta_deg": _sd([r["mean"]["mae.theta_deg"] for r in mine.values()]),
        }  # fmt: skip
    d, v = figures["default"], figures["train_dynamics"]
    if d["agent_seeds"] != v["agent_seeds"] or len(d["agent_seeds"]) < 2:
        return {
            "world": world,
            "figures": figures,
            "adopt": None,
            "why": "the rule needs both families on the same two or more agent seeds",
        }
    spread_theta = max(d["sd_mae_theta_deg"], v["sd_mae_theta_deg"])
    spread_x = max(d["sd_mae_x_cm"], v["sd_mae_x_cm"])
    checks = {
        "success_not_lower": v["success_rate"] >= d["success_rate"],
        "mae_theta_lower_by_more_than_spread": d["mae_theta_deg"] - v["mae_theta_deg"]
        > spread_theta,
        "mae_x_not_higher_by_more_than_spread": v["mae_x_cm"] - d["mae_x_cm"] <= spread_x,
    }  # fmt: skip
    return {"world": world, "figures": figures, "spread_theta_deg": spread_theta,
            "spread_x_cm": spread_x, "checks": checks, "adopt": all(checks.values())}  # fmt: skip


def _sd(values: list[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None  # None: one seed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                        help="agent seeds (each trains both families)")  # fmt: skip
    parser.add_argument("--out", default="results/tuning/train_dynamics.json")
    parser.add_argument("--agents", default=None, help="agents' folder (default: beside --out)")
    parser.add_argument(
        "--dynamics",
        default="mujoco-ranges",
        help="the ranges trained on and judged on (a preset or a JSON file)",
    )
    parser.add_argument("--default-agents", default=None, help="a sweep's points folder "
                        "whose agent stage trained the default family (e.g. "
                        "results/multiseed/points): copied instead of trained again")  # fmt: skip
    parser.add_argument("--validation-seeds", type=int, nargs="+", default=list(VALIDATION_SEEDS))
    parser.add_argument("--n", type=int, default=None, help="random starts per validation seed "
                        "(default 100; --smoke: 10)")  # fmt: skip
    parser.add_argument(
        "--phase-env-steps",
        type=int,
        default=None,
        help="every phase's env-step budget (default: the curriculum's)",
    )
    parser.add_argument("--num-envs", type=int, default=None)
    parser.add_argument(
        "--learning-starts",
        type=int,
        default=None,
        help="transitions before learning (default: the learner's)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes for the trials (mowerlib.evaluate.pool; 1: this one)",
    )
    parser.add_argument("--smoke", action="store_true", help="tiny trainings and 10 starts: "
                        "shows the study runs, decides nothing")  # fmt: skip
    args = parser.parse_args()
    if args.smoke:
        args.phase_env_steps = args.phase_env_steps or SMOKE["phase_env_steps"]
        args.num_envs = args.num_envs or SMOKE["num_envs"]
        args.n = args.n or SMOKE["n"]
        args.learning_starts = args.learning_starts or SMOKE["learning_starts"]
    n = args.n or 100
    try:
        ranges = load_dynamics_ranges(args.dynamics)
    except ValueError as err:
        parser.error(f"--dynamics: {err}")
    out = Path(args.out)
    agents = Path(args.agents) if args.agents else out.with_suffix("")
    agents.mkdir(parents=True, exist_ok=True)
    record = {"command": "python benchmarks/tuning/train_dynamics.py " + " ".join(sys.argv[1:]),
              "rule": __doc__[__doc__.index("The rule"):__doc__.index("    nice")].strip(),
              "dynamics_spec": args.dynamics, "dynamics": describe_dynamics(ranges),
              "protocol": "random", "seeds": args.validation_seeds, "n": n,
              "readings": "perfect", "reality": "default", "loop": "default (auto)",
              "training": {"phase_env_steps": args.phase_env_steps, "num_envs": args.num_envs,
                           "learning_starts": args.learning_starts},
              "smoke": args.smoke, "agents": str(agents), "rows": [], "training_runs": [],
              "complete": False, "decision": None}  # fmt: skip
    started = time.perf_counter()
    for seed in args.seeds:
        for family in FAMILIES:
            agent = agents / f"{family}-seed{seed}.pt"
            trained = train_agent(agent, family, seed, args.dynamics, args)
            record["training_runs"].append({"family": family, "agent_seed": seed,
                                            "agent": str(agent), **trained})  # fmt: skip
            for world in WORLDS:
                row = judge(agent, ranges if world == "dynamics" else None,
                            args.validation_seeds, n, args.workers)  # fmt: skip
                record["rows"].append({"family": family, "agent_seed": seed, "agent": str(agent),
                                       "world": world, **row})  # fmt: skip
                m = row["mean"]
                took = f"{trained['wall_s']} s" if "wall_s" in trained else "reused"
                print(f"{family:>14} seed {seed} {world:>8}: success {row['success_rate']:.3f} "
                      f"MAE X {m['mae.x_cm']:.2f} cm θ {m['mae.theta_deg']:.2f}° (mean θ "
                      f"{row['mean_theta_deg']:+.2f}°) max θ {m['max_abs.theta_deg']:.2f}° "
                      f"[train {took}, judge {row['seconds']} s]",
                      flush=True)  # fmt: skip
                record["wall_s"] = round(time.perf_counter() - started, 1)
                write_json_atomic(out, record)  # after every row: a cut-short study keeps it
    record["complete"] = True
    record["decision"] = decide(record["rows"])
    record["reported"] = decide(record["rows"], "ideal")
    write_json_atomic(out, record)
    verdict = record["decision"]
    print(
        f"decision ({'smoke run: not a verdict; ' if args.smoke else ''}rule of the module "
        f"doc): adopt={verdict['adopt']} {verdict.get('checks', verdict.get('why'))}"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
