"""The rules of benchmarks/tuning/RULES.md applied to the tuning records.

Agent settings (`agents.py` records; the rule of sweeps/tuning_agent.yaml): a variant
replaces the default when, through the default loop, its success rate (mean over agent and
validation seeds) is not lower and its mean MAE X and MAE θ are both lower. Since
sweeps/tuning_agent_five.yaml the rows must cover the same five agent seeds in both.

A variant that costs less (`--cheaper MARGIN`, e.g. a shorter final phase): it replaces the
default when its success rate is not lower and its MAE X and MAE θ are each at most MARGIN
above the default's (the same pooling). A variant built for the paper's plain loop's Y error
(`--plain-y MARGIN`, coasting at the line): through the plain loop, its success rate not
lower, its MAE Y lower and its MAE X and MAE θ each at most MARGIN above the default's.

Control-loop settings (`loop.py` records, `--loop`): a value replaces the default when, over
the same five agents and validation seeds, its success rate is not lower, neither MAE is
higher and at least one is lower. Rows are pooled from every record given, which must share
the field and the protocol (seeds, starts, detector, reality, other fields set).

    python benchmarks/tuning/decide.py results/tuning/agent_defaults_no_lr_decay_five.json \
        --default default --variant "no lr decay"
    python benchmarks/tuning/decide.py results/tuning/agent_defaults_perturbed_five.json \
        results/tuning/agent_defaults_no_lr_decay_five.json --variant "perturbed readings"
    python benchmarks/tuning/decide.py results/tuning/final_phase_3m.json \
        --variant "final 3M" --cheaper 0.05
    python benchmarks/tuning/decide.py results/tuning/coast_at_line.json \
        --default commands --variant coast --plain-y 0.05
    python benchmarks/tuning/decide.py --loop results/tuning/slow_zone_mode_agents_field.json \
        --default keep_steering --variant keep_curvature
    python benchmarks/tuning/decide.py --loop results/tuning/gate_jump_m_agents.json \
        --baseline results/tuning/slow_zone_mode_agents_field.json --default 0.15 --variant 0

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
    return {"agent_seeds": sorted(mine), **_pooled_runs(runs)}


def _pooled_runs(runs: list[dict]) -> dict:
    """Success, mean MAE X and θ, worst X and θ over runs (one per agent and seed)."""
    cell = lambda row, col: [p["table1"][row][col] for p in runs]  # noqa: E731
    has_y = all("y_cm" in p["table1"]["mae"] for p in runs)  # loop.py records: X and θ only
    return {"success_rate": float(np.mean([p["success_rate"] for p in runs])),
            "mae_x_cm": float(np.mean(cell("mae", "x_cm"))),
            "mae_y_cm": float(np.mean(cell("mae", "y_cm"))) if has_y else float("nan"),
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


def decide_cheaper(rows: list[dict], default: str, variant: str, margin: float) -> dict:
    """The rule for a variant that costs less (RULES.md, "A shorter final phase"): through
    the default loop, success not lower and MAE X and MAE θ each at most `margin` (a
    fraction, 0.05: 5 %) above the default's, over the same five agent seeds."""
    verdict = decide(rows, default, variant)
    d, v = verdict["figures"][default]["default"], verdict["figures"][variant]["default"]
    checks = {
        "success_not_lower": v["success_rate"] >= d["success_rate"],
        "mae_x_within_margin": v["mae_x_cm"] <= (1 + margin) * d["mae_x_cm"],
        "mae_theta_within_margin": v["mae_theta_deg"] <= (1 + margin) * d["mae_theta_deg"],
    }
    ratios = {"mae_x": v["mae_x_cm"] / d["mae_x_cm"],
              "mae_theta": v["mae_theta_deg"] / d["mae_theta_deg"]}  # fmt: skip
    return {"figures": verdict["figures"], "margin": margin, "ratios": ratios,
            "checks": checks, "replaces_default": all(checks.values())}  # fmt: skip


def decide_plain_y(rows: list[dict], default: str, variant: str, margin: float) -> dict:
    """The rule for a variant built for the paper's plain loop's Y error (RULES.md,
    "Coasting at the line"): through the plain loop, success not lower, MAE Y lower, and MAE
    X and MAE θ each at most `margin` above the default's, over the same five agent seeds."""
    verdict = decide(rows, default, variant)
    d, v = verdict["figures"][default]["plain"], verdict["figures"][variant]["plain"]
    for family, figures in ((default, d), (variant, v)):
        if np.isnan(figures["mae_y_cm"]):
            raise ValueError(f"family {family!r}'s plain-loop rows have no MAE Y (a loop.py "
                             "record holds X and θ only): the rule needs agents.py "
                             "rows")  # fmt: skip
    checks = {
        "success_not_lower": v["success_rate"] >= d["success_rate"],
        "mae_y_lower": v["mae_y_cm"] < d["mae_y_cm"],
        "mae_x_within_margin": v["mae_x_cm"] <= (1 + margin) * d["mae_x_cm"],
        "mae_theta_within_margin": v["mae_theta_deg"] <= (1 + margin) * d["mae_theta_deg"],
    }
    ratios = {"mae_x": v["mae_x_cm"] / d["mae_x_cm"], "mae_y": v["mae_y_cm"] / d["mae_y_cm"],
              "mae_theta": v["mae_theta_deg"] / d["mae_theta_deg"]}  # fmt: skip
    return {"figures": verdict["figures"], "margin": margin, "ratios": ratios,
            "checks": checks, "replaces_default": all(checks.values())}  # fmt: skip


PROTOCOL_KEYS = ("protocol", "seeds", "n", "detector", "reality", "set")


def _same_protocol(a: dict, b: dict, keys=PROTOCOL_KEYS) -> None:
    for key in keys:
        if (a.get(key) or None) != (b.get(key) or None):  # no "set" (older records): none
            raise ValueError(f"the records differ in {key!r}: {a.get(key)!r} and "
                             f"{b.get(key)!r}; pool only one protocol's rows")  # fmt: skip


def pooled_loop_record(records: list[dict], baseline: dict | None = None) -> dict:
    """One record of several `loop.py` records' rows (a variant measured in one, the default
    in another), which must share the field and the protocol. `baseline`: a record of another
    field whose row at that field's default (every field at its default) is this field's
    default row (the same protocol)."""
    first = records[0]
    for other in records[1:]:
        _same_protocol(first, other, ("field", *PROTOCOL_KEYS))
    rows = [r for record in records for r in record["rows"]]
    if baseline is not None:
        _same_protocol(first, baseline)
        base = [r for r in baseline["rows"] if r["value"] == baseline["default"]]
        if len(base) != 1:
            raise ValueError(f"the baseline record has no row at its default "
                             f"{baseline['field']} = {baseline['default']!r}")  # fmt: skip
        rows.append({**base[0], "value": first["default"]})
    return {**first, "rows": rows}


def _loop_figures(record: dict, value) -> dict:
    rows = [r for r in record["rows"] if str(r["value"]) == str(value)]
    if len(rows) != 1:
        known = [r["value"] for r in record["rows"]]
        raise ValueError(f"{record['field']} = {value!r} must be one row of the records; "
                         f"their values: {known}")  # fmt: skip
    runs = rows[0]["per_seed"]
    return {"agents": sorted({p["agent"] for p in runs}),
            "seeds": sorted({p["seed"] for p in runs}), "runs": len(runs),
            **_pooled_runs(runs),
            "mae_theta_deg_per_agent": [float(np.mean([p["table1"]["mae"]["theta_deg"]
                                                       for p in runs if p["agent"] == a]))
                                        for a in sorted({p["agent"] for p in runs})]}  # fmt: skip


def decide_loop(record: dict, default, variant) -> dict:
    """The loop rule on one `loop.py` record: both values' pooled figures and the verdict.
    The rule judges under the default reality only; a study under a changed one
    (`loop.py --reality-set`) is reported, not judged (RULES.md)."""
    if record.get("reality", "default") != "default":
        raise ValueError(f"the loop rule judges records made under the default reality; this "
                         f"one changed it ({record['reality']!r}): report it, do not decide by it")
    figures = {str(v): _loop_figures(record, v) for v in (default, variant)}
    d, v = figures[str(default)], figures[str(variant)]
    if d["agents"] != v["agents"] or len(d["agents"]) != len(FIVE_SEEDS):
        raise ValueError(f"the loop rule compares the same five agents for both values; got "
                         f"{d['agents']} and {v['agents']}")  # fmt: skip
    if d["seeds"] != v["seeds"] or d["runs"] != v["runs"]:
        raise ValueError(f"both values must run the same seeds: {d['seeds']} and {v['seeds']}")
    no_worse = (v["success_rate"] >= d["success_rate"] and v["mae_x_cm"] <= d["mae_x_cm"]
                and v["mae_theta_deg"] <= d["mae_theta_deg"])  # fmt: skip
    better = v["mae_x_cm"] < d["mae_x_cm"] or v["mae_theta_deg"] < d["mae_theta_deg"]
    return {"field": record["field"], "detector": record["detector"], "figures": figures,
            "replaces_default": bool(no_worse and better)}  # fmt: skip


def _main_loop(args) -> int:
    if args.default is None:
        raise SystemExit("--loop takes loop.py records and --default VALUE --variant VALUE")
    baseline = json.load(open(args.baseline)) if args.baseline else None
    record = pooled_loop_record([json.load(open(path)) for path in args.records], baseline)
    verdict = decide_loop(record, args.default, args.variant)
    for value, f in verdict["figures"].items():
        print(f"{verdict['field']} = {value:>14}: success {f['success_rate']:.4f}  MAE X "
              f"{f['mae_x_cm']:.3f} cm  MAE θ {f['mae_theta_deg']:.3f}°  max X "
              f"{f['max_x_cm']:.2f} cm  max θ {f['max_theta_deg']:.2f}°  MAE θ per agent "
              f"{[round(x, 2) for x in f['mae_theta_deg_per_agent']]}")  # fmt: skip
    word = "replaces" if verdict["replaces_default"] else "does not replace"
    print(f"by the loop rule, {args.variant!r} {word} {args.default!r}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("records", nargs="+", help="agents.py JSON records, rows pooled")
    parser.add_argument("--loop", action="store_true",
                        help="one loop.py record; --default and --variant are its values")
    parser.add_argument("--baseline", default=None,
                        help="--loop: a record of another field whose default row (every field "
                        "at its default) is the default row")  # fmt: skip
    parser.add_argument("--default", default=None,
                        help="the default's family name (agents.py: 'default') or value")
    parser.add_argument("--variant", required=True, help="the variant's family name or value")
    parser.add_argument("--cheaper", type=float, default=None, metavar="MARGIN",
                        help="the rule for a variant that costs less: not lower success, MAE X "
                        "and θ each at most MARGIN (0.05: 5 %%) above the default's")
    parser.add_argument("--plain-y", type=float, default=None, metavar="MARGIN",
                        help="the rule for a variant built for the plain loop's Y error: "
                        "through the plain loop, not lower success, lower MAE Y, MAE X and θ "
                        "each at most MARGIN above the default's")  # fmt: skip
    args = parser.parse_args()
    if args.loop:
        return _main_loop(args)
    args.default = args.default or "default"
    rows = [r for path in args.records for r in json.load(open(path))["rows"]]
    if args.plain_y is not None:
        verdict = decide_plain_y(rows, args.default, args.variant, args.plain_y)
        ratios = verdict["ratios"]
        print(f"plain loop: MAE X ×{ratios['mae_x']:.3f}, MAE Y ×{ratios['mae_y']:.3f}, MAE θ "
              f"×{ratios['mae_theta']:.3f} of the default's (margin {args.plain_y:.0%}); "
              f"checks {verdict['checks']}")  # fmt: skip
    elif args.cheaper is not None:
        verdict = decide_cheaper(rows, args.default, args.variant, args.cheaper)
        ratios = verdict["ratios"]
        print(f"MAE X ×{ratios['mae_x']:.3f}, MAE θ ×{ratios['mae_theta']:.3f} of the "
              f"default's (margin {args.cheaper:.0%}); checks {verdict['checks']}")
    else:
        verdict = decide(rows, args.default, args.variant)
    for family, loops in verdict["figures"].items():
        for loop, f in loops.items():
            print(f"{family:>20} {loop:>7}: success {f['success_rate']:.4f}  MAE X "
                  f"{f['mae_x_cm']:.3f} cm  MAE Y {f['mae_y_cm']:.3f} cm  MAE θ "
                  f"{f['mae_theta_deg']:.3f}°  max X "
                  f"{f['max_x_cm']:.2f} cm  max θ {f['max_theta_deg']:.2f}°")  # fmt: skip
    word = "replaces" if verdict["replaces_default"] else "does not replace"
    print(f"by the rule, {args.variant!r} {word} {args.default!r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
