"""Executing the numbered notebooks with papermill: used by `mowerlib reproduce` and the tests."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mowerlib.results import PROJECT_ROOT

__all__ = ["NotebookSpec", "NOTEBOOKS", "NOTEBOOK_DIR", "run_notebook"]

NOTEBOOK_DIR = PROJECT_ROOT / "notebooks"


@dataclass(frozen=True)
class NotebookSpec:
    """A numbered notebook, the parameters of a small ("smoke") run, and its record file."""

    name: str  # file name in notebooks/
    smoke_parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def stem(self) -> str:
        return Path(self.name).stem


NOTEBOOKS: tuple[NotebookSpec, ...] = (
    NotebookSpec("00_simulator.ipynb", {"BENCH_SCALE": 0.02, "ENVELOPE_STEPS": 5}),
    NotebookSpec(
        "01_labeling_and_detector.ipynb",
        {"N_TRAIN_IMAGES": 120, "N_TEST_IMAGES": 40, "EPOCHS": 2, "MAX_MINUTES": 1.0},
    ),
    NotebookSpec(
        "02_curriculum_training.ipynb",
        {"NUM_ENVS": 64, "PHASE_MAX_ENV_STEPS": [6000, 6000, 6000, 6000], "LEARNING_STARTS": 1000},
    ),
    NotebookSpec(
        "03_hardware_evaluation.ipynb",
        {
            "PROTOCOL": "random",
            "N_TRIALS": 3,
            "DOCK_TRIALS": 3,
            "SWEEP_TRIALS": 3,
            "SWEEP_LEVELS": {
                "reading noise": [0, 2],
                "dropped detections": [0, 0.2],
                "latency": [0, 2],
                "slip": [0, 0.2],
                "camera mounting": [0, 4],
            },
        },
    ),
    NotebookSpec(
        "04_mujoco_hardware.ipynb",
        {"N_TEST_IMAGES": 12, "PROTOCOL": "random", "N_TRIALS": 2},
    ),
)


def run_notebook(
    spec: NotebookSpec,
    results: Path,
    executed_dir: Path,
    smoke: bool = False,
    parameters: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Execute one notebook into `executed_dir`, writing results under `results`; return the
    record it wrote (`results/<stem>.json`) with the wall-clock time added."""
    import papermill as pm

    source = NOTEBOOK_DIR / spec.name
    if not source.exists():
        raise FileNotFoundError(f"notebook {source} not found")
    params = dict(spec.smoke_parameters) if smoke else {}
    params.update(parameters or {})
    params["RESULTS_DIR"] = str(results)
    executed_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pm.execute_notebook(
        str(source),
        str(executed_dir / spec.name),
        parameters=params,
        cwd=str(NOTEBOOK_DIR),
        progress_bar=False,
        kernel_name="python3",
    )
    elapsed = time.perf_counter() - t0
    record_path = results / f"{spec.stem}.json"
    if not record_path.exists():
        raise RuntimeError(f"notebook {spec.name} ran but did not write its record {record_path}")
    record = json.loads(record_path.read_text())
    record["_wall_clock_s"] = elapsed
    return record
