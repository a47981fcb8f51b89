"""`mowerlib reproduce --check`: bands from the multi-seed spread, the table, the exit code."""

from __future__ import annotations

import copy
import math

import pytest

from mowerlib.cli import main
from mowerlib.reproduction import CHECKS, band, check_reproduction, format_checks

SEEDS = 5


def cell(base: float) -> dict:
    return {"values": [base * (1 + 0.05 * k) for k in range(SEEDS)]}


def table(base: float) -> dict:
    return {row: {col: cell(base) for col in ("x_cm", "y_cm", "theta_deg")}
            for row in ("max_abs", "mae", "rmse")}  # fmt: skip


SPREAD = {
    "table1": table(1.0),
    "success": {"per_seed": [1.0] * SEEDS},
    "perfect": {"table1": table(0.5), "success": {"per_seed": [1.0, 1.0, 1.0, 1.0, 0.98]}},
    "detector": {"map50": [0.95, 0.96, 0.955, 0.95, 0.96]},
}


def record_table(value: float) -> dict:
    return {row: {col: value for col in ("x_cm", "y_cm", "theta_deg")}
            for row in ("max_abs", "mae", "rmse")}  # fmt: skip


RECORDS = {
    "01_labeling_and_detector.json": {"metrics": {"field detector, field test": {"map50": 0.957}}},
    "02_curriculum_training.json": {"paper90_perfect": {"success_rate": 1.0,
                                                         "table1": record_table(0.55)}},
    "03_hardware_evaluation.json": {"success_rate": 1.0, "table1": record_table(1.1)},
}


def test_band_is_the_99_percent_prediction_interval_for_one_more_seed():
    values = [1.0, 1.2, 0.9, 1.1, 1.05]
    low, high = band(values, resolution=0.001)
    from scipy import stats  # here: scipy.stats costs seconds of the suite's collection

    n, mean, sd = 5, sum(values) / 5, stats.tstd(values)
    half = stats.t.ppf(0.995, n - 1) * sd * math.sqrt(1 + 1 / n)
    assert (low, high) == pytest.approx((mean - half, mean + half))
    # no spread at all (every seed docked 90/90): one trial of 90 either way, inside [0, 1]
    assert band([1.0] * 5, 1 / 90, upper=1.0) == pytest.approx((1 - 1 / 90, 1.0))
    with pytest.raises(ValueError, match="at least 2 seeds, got 1"):
        band([1.0], 0.001)


def test_every_figure_inside_its_band_passes_and_one_outside_fails():
    rows = check_reproduction(RECORDS, RECORDS, SPREAD)
    assert len(rows) == len(CHECKS) == 1 + 1 + 9 + 1 + 9
    assert all(r["ok"] for r in rows), format_checks(rows)
    worse = copy.deepcopy(RECORDS)
    worse["03_hardware_evaluation.json"]["table1"]["mae"]["theta_deg"] = 2.5
    worse["03_hardware_evaluation.json"]["success_rate"] = 85 / 90
    rows = check_reproduction(RECORDS, worse, SPREAD)
    bad = [r["figure"] for r in rows if not r["ok"]]
    assert bad == ["vision loop: success", "vision loop: mae theta_deg"]
    text = format_checks(rows)
    assert "19 of 21 figures inside their bands" in text and " NO" in text


def test_only_the_regenerated_records_are_checked():
    only = {"02_curriculum_training.json": RECORDS["02_curriculum_training.json"]}
    rows = check_reproduction(RECORDS, only, SPREAD)
    assert {r["figure"].split(":")[0] for r in rows} == {"perfect readings"}


def test_a_missing_figure_names_its_keys():
    broken = copy.deepcopy(RECORDS)
    del broken["03_hardware_evaluation.json"]["table1"]["rmse"]
    with pytest.raises(KeyError, match="table1.rmse"):
        check_reproduction(RECORDS, broken, SPREAD)


def test_check_refuses_smoke_and_a_missing_spread(tmp_path, capsys):
    assert main(["reproduce", "--check", "--smoke", "--results", str(tmp_path)]) != 0
    assert "--smoke runs small parameters" in capsys.readouterr().err
    assert main(["reproduce", "--check", "--multiseed", str(tmp_path / "none.json"),
                 "--results", str(tmp_path)]) != 0  # fmt: skip
    assert "mowerlib sweep sweeps/multiseed.yaml" in capsys.readouterr().err
    assert not (tmp_path / "notebooks").exists()  # refused before running anything


def test_reproduction_pins_the_floating_point_path_and_records_the_machine(monkeypatch):
    from pathlib import Path

    from mowerlib.reproduction import FLOATING_POINT_PINS, machine_record, pin_floating_point

    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    if " avx2" not in flags:
        pytest.skip("this CPU has no AVX2: the pinned path cannot be checked here")
    for key in FLOATING_POINT_PINS:
        monkeypatch.delenv(key, raising=False)
    environ = {}
    assert pin_floating_point(environ) == FLOATING_POINT_PINS == environ
    for key, value in FLOATING_POINT_PINS.items():
        monkeypatch.setenv(key, value)
    machine = machine_record()  # a fresh interpreter under the pins
    assert machine["torch"]["capability"] == "AVX2"
    assert machine["torch"]["threads"] == int(FLOATING_POINT_PINS["OMP_NUM_THREADS"])
    assert machine["pins"] == FLOATING_POINT_PINS and machine["cpu_model"] != "unknown"
    # OpenCV dispatches nothing above AVX2 (a feature it would use is listed without "?")
    above = [f for f in machine["torch"]["opencv_dispatch"].split()
             if ("AVX512" in f or "VNNI" in f) and not f.endswith("?")]  # fmt: skip
    assert above == [], machine["torch"]["opencv_dispatch"]


# sha256 of a field dataset (6 frames, seed 5: images, labels, poses; not data.yaml, which
# names its folder) rendered on the pinned path: the bytes an AVX2-only CPU renders, from
# which the committed field detector was trained. On a CPU with AVX-512, OpenCV's own kernels
# rendered other bytes (2cb7b8f8…) until OPENCV_CPU_DISABLE joined the pins.
PINNED_FIELD_FRAMES_SHA256 = "9dc69a37272ddd4ac3822812867379c1a73b99b887536efad094762c460d1069"
FIELD_FRAMES = r"""
import hashlib, sys
from pathlib import Path
from mowerlib.detect.dataset import make_dataset
out = Path(sys.argv[1])
make_dataset("field", 6, out, 5, progress=False)
digest = hashlib.sha256()
for path in sorted(p for p in out.rglob("*") if p.is_file() and p.name != "data.yaml"):
    digest.update(str(path.relative_to(out)).encode() + path.read_bytes())
print(digest.hexdigest())
"""


def test_field_frames_on_the_pinned_path_are_the_reference_bytes(tmp_path):
    import os
    import subprocess
    import sys

    from mowerlib.reproduction import FLOATING_POINT_PINS

    env = {**os.environ, **FLOATING_POINT_PINS}
    done = subprocess.run([sys.executable, "-c", FIELD_FRAMES, str(tmp_path / "frames")],
                          env=env, capture_output=True, text=True, check=True)  # fmt: skip
    assert done.stdout.strip().splitlines()[-1] == PINNED_FIELD_FRAMES_SHA256
