"""Executing the numbered notebooks with papermill: used by `mowerlib reproduce` and the tests."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mowerlib.progress import ENV_VAR as PROGRESS_ENV_VAR
from mowerlib.results import PROJECT_ROOT, repo_relative

__all__ = ["NotebookSpec", "NOTEBOOKS", "NOTEBOOK_DIR", "run_notebook", "smoke_parameters"]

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
        {"N_TRAIN_IMAGES": 80, "N_TEST_IMAGES": 24, "EPOCHS": 2, "MAX_MINUTES": 1.0,
         "N_PHOTOS": 8},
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


def smoke_parameters(notebook: str) -> dict[str, Any]:
    """The small ("smoke") values of notebook `notebook` (its stem or file name): what a
    notebook's `SMOKE = True` applies, and what the tests and `reproduce --smoke` pass."""
    for spec in NOTEBOOKS:
        if notebook in (spec.stem, spec.name):
            return dict(spec.smoke_parameters)
    raise ValueError(f"unknown notebook {notebook!r}; known: {[s.stem for s in NOTEBOOKS]}")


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
    params["RESULTS_DIR"] = repo_relative(str(results))  # "results": no machine path recorded
    executed_dir.mkdir(parents=True, exist_ok=True)
    executed = executed_dir / spec.name
    previous = os.environ.get(PROGRESS_ENV_VAR)
    os.environ[PROGRESS_ENV_VAR] = "lines"  # the kernel inherits it: printed progress lines
    t0 = time.perf_counter()
    try:
        pm.execute_notebook(
            str(source),
            str(executed),
            parameters=params,
            cwd=str(NOTEBOOK_DIR),
            progress_bar=False,
            kernel_name="python3",
        )
    finally:
        if previous is None:
            os.environ.pop(PROGRESS_ENV_VAR, None)
        else:
            os.environ[PROGRESS_ENV_VAR] = previous
    elapsed = time.perf_counter() - t0
    _relative_papermill_metadata(executed)
    record_path = results / f"{spec.stem}.json"
    if not record_path.exists():
        raise RuntimeError(f"notebook {spec.name} ran but did not write its record {record_path}")
    record = json.loads(record_path.read_text())
    record["_wall_clock_s"] = elapsed
    return record


def _relative_papermill_metadata(path: Path) -> None:
    """papermill records the input and output paths it was given in the executed notebook's
    metadata; written relative to the repository so no machine path is committed."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    meta = nb.metadata.get("papermill", {})
    for key in ("input_path", "output_path"):
        if key in meta:
            meta[key] = repo_relative(meta[key])
    nbformat.write(nb, path)
