"""Train the curriculum for one or more seeds and evaluate each on paper90 (perfect readings).

    .venv/bin/python benchmarks/train_agent.py --seeds 0 1 2 3 4 \
        --json results/benchmarks/agent_training.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch

from mowerlib.agent import CurriculumConfig, DQNConfig, train
from mowerlib.evaluate import evaluate_agent
from mowerlib.results import write_json_atomic


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--out", default="/tmp/agent_bench")
    p.add_argument("--json", default=None)
    p.add_argument("--set", nargs="*", default=[], help="curriculum field=value overrides")
    p.add_argument("--dqn", nargs="*", default=[], help="dqn field=value overrides")
    p.add_argument("--progress", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)

    def parse(overrides):
        out = {}
        for item in overrides:
            k, v = item.split("=", 1)
            out[k] = json.loads(v) if v[:1] in "[{" else eval(v)  # noqa: S307 (bench script)
            if isinstance(out[k], list):
                out[k] = tuple(out[k])
        return out

    runs = []
    for seed in args.seeds:
        dqn = DQNConfig(**{**parse(args.dqn), "seed": seed})
        cfg = CurriculumConfig(**{**parse(args.set), "dqn": dqn, "seed": seed})
        out = Path(args.out) / f"seed{seed}"
        t0 = time.perf_counter()
        result = train(out / "agent.pt", cfg, progress=args.progress)
        wall = time.perf_counter() - t0
        summary = evaluate_agent(out / "agent.pt", "paper90", out / "paper90", seed=seed)
        c = result.curriculum
        run = {
            "seed": seed,
            "train_wall_s": wall,
            "env_steps": c.env_steps,
            "updates": c.updates,
            "env_steps_per_s": c.env_steps_per_s,
            "updates_per_s": c.updates_per_s,
            "phases": [
                {
                    k: ph[k]
                    for k in (
                        "phase",
                        "env_steps",
                        "episodes",
                        "wall_s",
                        "moving_average",
                        "reached_threshold",
                    )
                }
                for ph in c.summary()["phases"]
            ],
            "paper90": {
                k: summary[k] for k in ("success_rate", "n_trials", "table1", "ends", "mean_steps")
            },
        }
        runs.append(run)
        t = summary["table1"]
        print(
            f"seed {seed}: {wall:.0f} s, {c.env_steps_per_s:,.0f} env-steps/s, "
            f"{c.updates_per_s:,.0f} updates/s | success {summary['success_rate']:.3f} | "
            f"MAE x {t['mae']['x_cm']:.2f} cm y {t['mae']['y_cm']:.2f} cm "
            f"θ {t['mae']['theta_deg']:.2f}° | max x {t['max_abs']['x_cm']:.2f} cm "
            f"y {t['max_abs']['y_cm']:.2f} θ {t['max_abs']['theta_deg']:.2f}°",
            flush=True,
        )
        for ph in run["phases"]:
            print("   ", ph, flush=True)
    if args.json:
        write_json_atomic(
            args.json,
            {"config": dataclasses.asdict(cfg), "runs": runs},
        )


if __name__ == "__main__":
    main()
