"""The files of an evaluation: trials.csv, table1.csv and summary.json (Table I's markdown
and LaTeX and Fig. 6 come from `mowerlib.report`)."""

from __future__ import annotations

import csv
import dataclasses
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mowerlib.core.dynamics import describe_dynamics
from mowerlib.evaluate import metrics
from mowerlib.evaluate.metrics import TrialResult
from mowerlib.results import write_atomic, write_json_atomic

if TYPE_CHECKING:
    from mowerlib.evaluate.runners import LoopSetup

__all__ = ["write_results", "describe_setup"]


def write_results(
    results: list[TrialResult], out_dir: str | os.PathLike, extra: dict | None = None
) -> dict:
    """Write trials.csv, table1.csv and summary.json into `out_dir`; return the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(out / "trials.csv", metrics.TRIAL_COLUMNS, [r.row() for r in results])
    table = metrics.table1(results)
    _write_csv(
        out / "table1.csv",
        ("error",) + metrics.TABLE1_COLUMNS,
        [{"error": row, **table[row]} for row in metrics.TABLE1_ROWS],
    )
    summary = {
        "success_rate": metrics.success_rate(results),
        "n_trials": len(results),
        "n_success": int(sum(r.success for r in results)),
        "n_distinct_trials": metrics.distinct_trials(results),
        "ends": {e: sum(r.end == e for r in results) for e in ("docked", "failed", "time_limit")},
        "mean_steps": float(np.mean([r.steps for r in results])),
        "table1": table,
        **(extra or {}),
    }
    write_json_atomic(out / "summary.json", summary)
    return summary


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            for row in rows:
                writer.writerow(
                    {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
                )

    write_atomic(path, write)


def describe_setup(setup: LoopSetup) -> dict:
    """A JSON-ready description of a `LoopSetup` (the detector by its path when it has one)."""
    detector = setup.detector
    if detector is not None and not isinstance(detector, str | os.PathLike):
        detector = getattr(detector, "path", type(detector).__name__)
    return {
        "detector": str(detector) if detector is not None else None,
        "readings": "detector on rendered frames" if detector is not None else "perfect",
        "style": setup.style if detector is not None else None,
        "reality": dataclasses.asdict(setup.reality),
        "control": dataclasses.asdict(setup.control),
        "transport": setup.transport,
        **({"install": _camera_fields(setup.install)} if setup.install is not None else {}),
        **({"camera_file": _camera_fields(setup.camera)} if setup.camera is not None else {}),
        **({"dynamics": describe_dynamics(setup.dynamics)} if setup.dynamics is not None
           and not getattr(setup.dynamics, "is_ideal", False) else {}),
        **({"light": setup.light} if detector is not None and setup.style == "field"
           and setup.light != "daytime" else {}),  # the default's records stay as they were
    }  # fmt: skip


def _camera_fields(camera) -> dict:
    from mowerlib.control.calibration import CALIBRATED_FIELDS

    return {f: getattr(camera, f) for f in ("camera_y_m", *CALIBRATED_FIELDS)}
