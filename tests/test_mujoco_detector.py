"""The committed MuJoCo detector (results/detector-mujoco.pt) on fresh MuJoCo frames of a
seed no training or test set used: it finds the markers to a pixel, the field detector less
well (the transfer gap the README reports on 600 images)."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, before MuJoCo loads
pytest.importorskip("mujoco")

from mowerlib.detect.infer import MarkerDetector  # noqa: E402
from mowerlib.detect.labels import load_split  # noqa: E402
from mowerlib.detect.metrics import evaluate_detector  # noqa: E402
from mowerlib.world.mujoco.dataset import make_mujoco_dataset  # noqa: E402

RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.fixture(scope="module")
def fresh_split(tmp_path_factory):
    out = tmp_path_factory.mktemp("mujoco-fresh")
    make_mujoco_dataset(60, out, seed=77, progress=False)
    return load_split(out, "all")


def test_mujoco_detector_finds_the_markers_to_a_pixel(fresh_split):
    metrics = evaluate_detector(MarkerDetector.load(RESULTS / "detector-mujoco.pt"), fresh_split)
    median = metrics["center_error_px"]["median"]
    assert metrics["map50"] >= 0.9, f"MuJoCo detector mAP@0.5 {metrics['map50']:.3f} < 0.9"
    assert median <= 1.0, f"MuJoCo detector median center error {median:.3f} px > 1 px"
    assert metrics["miss_rate"] <= 0.05, f"missed {metrics['miss_rate']:.1%} of the markers"
