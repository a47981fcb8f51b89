"""`mowerlib reproduce --check`: the regenerated figures against the committed records, each
within a tolerance band taken from the multi-seed spread (`results/multiseed/summary.json`).

The band of a figure is the 99 % prediction interval for one more seed, from the values of
the n seeds of the multi-seed sweep: mean ± t(0.995, n − 1) · sd · √(1 + 1/n) (sd with
ddof = 1), widened to at least one unit of the figure's resolution on each side (one trial
of 90 for a rate; 0.001 for a table cell, its printed precision) and clipped to the figure's
range. A reproduction on another machine is another draw of the same pipeline: CPU kernels
differ, so the same seed need not give the same bits, and the seeds' spread says how far
it may land.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["CHECKS", "Check", "snapshot_records", "check_reproduction", "format_checks"]

_ROWS = ("max_abs", "mae", "rmse")
_COLS = ("x_cm", "y_cm", "theta_deg")


@dataclass(frozen=True)
class Check:
    """A figure of a notebook's record, and where the multi-seed summary keeps its spread."""

    name: str
    record: str  # the record file under results/
    path: tuple[str, ...]  # keys into the record
    spread: tuple[str, ...]  # keys into the multi-seed summary: the per-seed values
    resolution: float  # the smallest meaningful difference (one trial, the printed digits)
    upper: float = math.inf  # the figure's range is [0, upper]


def _table_checks(label: str, record: str, prefix: tuple[str, ...],
                  spread: tuple[str, ...]) -> list[Check]:  # fmt: skip
    return [Check(f"{label}: {row} {col}", record, (*prefix, row, col),
                  (*spread, "table1", row, col, "values"), 0.001)
            for row in _ROWS for col in _COLS]  # fmt: skip


CHECKS: tuple[Check, ...] = (
    Check("field detector mAP@0.5", "01_labeling_and_detector.json",
          ("metrics", "field detector, field test", "map50"), ("detector", "map50"), 0.001, 1.0),
    Check("perfect readings: success", "02_curriculum_training.json",
          ("paper90_perfect", "success_rate"), ("perfect", "success", "per_seed"), 1 / 90, 1.0),
    *_table_checks("perfect readings", "02_curriculum_training.json", ("paper90_perfect",
                   "table1"), ("perfect",)),
    Check("vision loop: success", "03_hardware_evaluation.json", ("success_rate",),
          ("success", "per_seed"), 1 / 90, 1.0),
    *_table_checks("vision loop", "03_hardware_evaluation.json", ("table1",), ()),
)  # fmt: skip
"""The figures checked: those the multi-seed sweep spreads (the field detector, the agent
with perfect readings, and the full vision loop under the default reality, each on the 90
paper trials). Notebook 00's benchmark, notebook 03's robustness and docking figures and
notebook 04's MuJoCo tables have no multi-seed spread yet and are not checked."""


def _get(tree: Mapping, keys: Sequence[str], what: str):
    node = tree
    for i, key in enumerate(keys):
        if not isinstance(node, Mapping) or key not in node:
            raise KeyError(f"{what} has no {'.'.join(keys[: i + 1])!r}")
        node = node[key]
    return node


def band(values: Sequence[float], resolution: float, upper: float = math.inf) -> tuple:
    """The 99 % prediction interval for one more seed from `values` (see the module)."""
    from scipy import stats

    n = len(values)
    if n < 2:
        raise ValueError(f"a band needs the values of at least 2 seeds, got {n}")
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = max(float(stats.t.ppf(0.995, n - 1)) * sd * math.sqrt(1 + 1 / n), resolution)
    return max(0.0, mean - half), min(upper, mean + half)


def snapshot_records(results: Path) -> dict[str, dict]:
    """The committed records the checks read, loaded before a reproduction overwrites them."""
    out = {}
    for name in sorted({c.record for c in CHECKS}):
        path = Path(results) / name
        if not path.is_file():
            raise FileNotFoundError(f"no committed record {path} to check the reproduction "
                                    "against (a clean clone has it)")  # fmt: skip
        out[name] = json.loads(path.read_text())
    return out


def check_reproduction(committed: Mapping[str, Mapping], reproduced: Mapping[str, Mapping],
                       spread: Mapping) -> list[dict]:  # fmt: skip
    """One row per check of a record in `reproduced`: figure, committed, reproduced, band
    (low, high), ok."""
    rows = []
    for c in (c for c in CHECKS if c.record in reproduced):
        values = [float(v) for v in _get(spread, c.spread, "the multi-seed summary")]
        low, high = band(values, c.resolution, c.upper)
        new = float(_get(reproduced[c.record], c.path, f"the reproduced {c.record}"))
        old = float(_get(committed[c.record], c.path, f"the committed {c.record}"))
        rows.append({"figure": c.name, "committed": old, "reproduced": new,
                     "band": (low, high), "ok": low <= new <= high})  # fmt: skip
    return rows


def format_checks(rows: Sequence[Mapping]) -> str:
    width = max(len(r["figure"]) for r in rows)
    lines = [f"{'figure':<{width}}  {'committed':>10}  {'reproduced':>10}  "
             f"{'band':>19}  ok"]  # fmt: skip
    for r in rows:
        low, high = r["band"]
        lines.append(f"{r['figure']:<{width}}  {r['committed']:>10.3f}  {r['reproduced']:>10.3f}"
                     f"  [{low:>7.3f}, {high:>7.3f}]  {'yes' if r['ok'] else 'NO'}")  # fmt: skip
    bad = sum(not r["ok"] for r in rows)
    lines.append(f"{len(rows) - bad} of {len(rows)} figures inside their bands")
    return "\n".join(lines)
