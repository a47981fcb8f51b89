"""The rule of sweeps/tuning_agent.yaml applied to the rows of `agents.py` records: a variant
replaces the default when, through the default loop, its success rate (mean over agent and
validation seeds) is not lower and its mean MAE X and MAE θ are both lower. Since
sweeps/tuning_agent_five.yaml the rows must cover the same five agent seeds in both.

    python benchmarks/tuning/decide.py results/tuning/agent_defaults_no_lr_decay_five.json \
        --default default --variant "no lr decay"
    python benchmarks/tuning/decide.py results/tuning/agent_defaults_perturbed_five.json \
        results/tuning/agent_defaults_no_lr_decay_five.json --variant "perturbed readings"

Rows are pooled from every record given (a family measured in one record, its default in
another, under the same protocol); the figures are pooled over agents and validation seeds.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

FIVE_SEEDS = (0, 1, 2, 3, 4)


def pooled(rows: list[dict], family: str, loop: str) -> dict:
    """One family's figures through one loop, pooled over its agents and validation seeds."""
    mine = {r["agent_seed"]: r for r in rows if r["family"] == family and r["loop"] == loop}
    if not mine:
        known = sorted({r["family"] for r in rows})
        raise ValueError(f"no {loop!r}-loop rows for family {family!r}; known: {known}")
    runs = [p for r in mine.values() for p in r["per_seed"]]
    cell = lambda row, col: [p["table1"][row][col] for p in runs]  # noqa: E731
    return {"agent_seeds": sorted(mine), "success_rate": float(np.mean([p["success_rate"]
                                                                        for p in runs])),
            "mae_x_cm": float(np.mean(cell("mae", "x_cm"))),
            "mae_theta_deg": float(np.mean(cell("mae", "theta_deg"))),
            "max_x_cm": float(np.max(cell("max_abs", "x_cm"))),
            "max_theta_deg": float(np.max(cell("max_abs", "theta_deg")))}  # fmt: skip


def decide(rows: list[dict], default: str, variant: str) -> dict:
    """Both families' pooled figures (default and plain loop) and the rule's verdict."""
    figures = {f: {loop: pooled(rows, f, loop) for loop in ("default", "plain")}
               for f in (default, variant)}  # fmt: skip
    d, v = figures[default]["default"], figures[variant]["default"]
    if d["agent_seeds"] != v["agent_seeds"] or tuple(v["agent_seeds"]) != FIVE_SEEDS:
        raise ValueError(f"the rule compares agent seeds {list(FIVE_SEEDS)} in both families; "
                         f"got {d['agent_seeds']} and {v['agent_seeds']}")  # fmt: skip
    replaces = (v["success_rate"] >= d["success_rate"] and v["mae_x_cm"] < d["mae_x_cm"]
                and v["mae_theta_deg"] < d["mae_theta_deg"])  # fmt: skip
    return {"figures": figures, "replaces_default": replaces}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("records", nargs="+", help="agents.py JSON records, rows pooled")
    parser.add_argument("--default", default="default", help="the default's family name")
    parser.add_argument("--variant", required=True, help="the variant's family name")
    args = parser.parse_args()
    rows = [r for path in args.records for r in json.load(open(path))["rows"]]
    verdict = decide(rows, args.default, args.variant)
    for family, loops in verdict["figures"].items():
        for loop, f in loops.items():
            print(f"{family:>20} {loop:>7}: success {f['success_rate']:.4f}  MAE X "
                  f"{f['mae_x_cm']:.3f} cm  MAE θ {f['mae_theta_deg']:.3f}°  max X "
                  f"{f['max_x_cm']:.2f} cm  max θ {f['max_theta_deg']:.2f}°")  # fmt: skip
    word = "replaces" if verdict["replaces_default"] else "does not replace"
    print(f"by the rule, {args.variant!r} {word} {args.default!r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
