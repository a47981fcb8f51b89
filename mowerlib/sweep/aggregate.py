"""The sweep's aggregates over the grid: `AGGREGATES[name](stages, tasks)` -> the summary's keys."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mowerlib.sweep.task import SweepTask, point_label

__all__ = ["AGGREGATES", "aggregate_table1", "aggregate_robustness"]


_SEED_KEYS = ("seed", "run_seed")  # what a group's runs differ in


def _evaluations(tasks: list[SweepTask], stage: str = "evaluate") -> list[tuple[dict, dict]]:
    return [(t.point, t.record["figures"]) for t in tasks if t.stage == stage]


def aggregate_table1(stages: tuple[str, ...], tasks: list[SweepTask]) -> dict:
    """Table I over the grid's runs (seeds): per cell the mean and a 95 % bootstrap interval
    (scipy.stats.bootstrap, BCa, 9999 resamples, fixed seed); the pooled success rate with
    a Wilson interval; how many runs are at or below the paper in every cell. The same for
    the `perfect` stage (perfect readings in the training env) under `perfect`, and the
    detector stage's figures per seed under `detector`, when the spec has them. A spec
    without an `evaluate` stage takes its `mujoco` stage (the MuJoCo world) as the table;
    one with both gives each world's under `worlds` ("kinematic", "mujoco"). A grid with
    keys besides the seed (a variation, a controller) gives one table per group of points
    that differ only in their seed, under `groups` ("key=value,…")."""
    if "evaluate" in stages and "mujoco" in stages:
        return {"worlds": {"kinematic": _table1_grouped(_evaluations(tasks, "evaluate")),
                           "mujoco": _table1_grouped(_evaluations(tasks, "mujoco"))}}
    runs = _evaluations(tasks, "evaluate" if "evaluate" in stages else "mujoco")
    out = _table1_grouped(runs)
    if "groups" in out:
        return out
    if "perfect" in stages:
        out["perfect"] = _table1_over(_evaluations(tasks, "perfect"))
    if "detector" in stages:
        runs = _evaluations(tasks, "detector")
        out["detector"] = {"map50": [fig["map50"] for _, fig in runs],
                           "seeds": [p.get("seed") for p, _ in runs]}  # fmt: skip
    return out


def _table1_grouped(runs: list[tuple[dict, dict]]) -> dict:
    """One table over `runs`, or {"groups": {label: table}} when their points differ in
    more than the seed."""
    groups: dict[str, list] = {}
    for point, fig in runs:
        groups.setdefault(point_label(point, _SEED_KEYS), []).append((point, fig))
    if len(groups) > 1:
        return {"groups": {label: _table1_over(group) for label, group in sorted(groups.items())}}
    return _table1_over(runs)


def _table1_over(runs: list[tuple[dict, dict]]) -> dict:
    import numpy as np
    from scipy import stats

    from mowerlib.report import PAPER_TABLE1

    if not runs:
        return {"n_seeds": 0}
    table: dict[str, dict[str, dict]] = {}
    for row, cols in PAPER_TABLE1.items():
        table[row] = {}
        for col, paper in cols.items():
            values = np.array([fig["table1"][row][col] for _, fig in runs], dtype=float)
            cell = {"mean": float(values.mean()), "values": values.tolist(), "paper": paper}
            if len(values) >= 2 and np.ptp(values) > 0:
                ci = stats.bootstrap((values,), np.mean, confidence_level=0.95,
                                     n_resamples=9999, method="BCa",
                                     random_state=np.random.default_rng(0)).confidence_interval
                cell["ci_low"], cell["ci_high"] = float(ci.low), float(ci.high)
            else:  # one run, or all equal: no spread to resample
                cell["ci_low"] = cell["ci_high"] = float(values.mean())
            table[row][col] = cell
    k = int(sum(fig["n_success"] for _, fig in runs))
    n = int(sum(fig["n_trials"] for _, fig in runs))
    wilson = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    below = [all(fig["table1"][r][c] <= PAPER_TABLE1[r][c] for r in PAPER_TABLE1
                 for c in PAPER_TABLE1[r]) for _, fig in runs]  # fmt: skip
    return {
        "n_seeds": len(runs),
        "seeds": [p.get("seed") for p, _ in runs],
        "table1": table,
        "success": {"k": k, "n": n, "rate": k / n, "ci_low": float(wilson.low),
                    "ci_high": float(wilson.high),
                    "per_seed": [fig["success_rate"] for _, fig in runs]},  # fmt: skip
        "seeds_at_or_below_paper_in_every_cell": int(sum(below)),
    }


def aggregate_robustness(stages: tuple[str, ...], tasks: list[SweepTask]) -> dict:
    """Per factor, controller and level: the success rate and Table I (as the in-process
    robustness sweep reports them)."""
    out: dict[str, Any] = {}
    for point, fig in sorted(_evaluations(tasks), key=lambda r: (str(r[0].get("factor")),
                                                                 float(r[0].get("level", 0)))):
        factor = out.setdefault(str(point.get("factor")), {})
        ctl = factor.setdefault(str(point.get("controller", "ddqn")), [])
        ctl.append({"level": point.get("level"), "success_rate": fig["success_rate"],
                    "table1": fig["table1"]})  # fmt: skip
    return {"robustness": out}


AGGREGATES: dict[str, Callable] = {"table1": aggregate_table1,
                                   "robustness": aggregate_robustness}  # fmt: skip
