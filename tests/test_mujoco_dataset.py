"""`mowerlib dataset --style mujoco`: the YOLO layout of the other styles, labels from the
segmentation that agree with the projection where nothing hides a marker, deterministic."""

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, before MuJoCo loads
pytest.importorskip("mujoco")

from mowerlib.cli import main  # noqa: E402
from mowerlib.detect.labels import load_split, read_data_yaml  # noqa: E402
from mowerlib.geometry import Geometry  # noqa: E402


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("mujoco") / "ds"
    assert main(["dataset", "--style", "mujoco", "--n", "30", "--out", str(out), "--seed", "4",
                 "--quiet"]) == 0  # fmt: skip
    return out


def test_layout_and_metadata(dataset):
    for split, count in (("train", 24), ("val", 3), ("test", 3)):
        images = sorted((dataset / "images" / split).glob("*.png"))
        labels = sorted((dataset / "labels" / split).glob("*.txt"))
        assert len(images) == len(labels) == count, f"{split}: {len(images)} images"
    meta = read_data_yaml(dataset)
    assert (meta["style"], meta["n"], meta["seed"]) == ("mujoco", 30, 4)


def test_labels_agree_with_the_poses_where_markers_are_whole(dataset):
    split = load_split(dataset, "train")
    poses = np.loadtxt(dataset / "poses_train.csv", delimiter=",", skiprows=1)
    poses[:, 2] = np.radians(poses[:, 2])
    geometry = Geometry()
    truth = (geometry.marker_boxes(poses) + 1) * np.array([160, 90, 160, 90])  # (N, 2, 4) px
    whole = geometry.markers_in_view(poses, margin=0.05)
    assert split.present.mean() > 0.7, f"only {split.present.mean():.0%} of markers labelled"
    centers = (split.boxes[..., :2] + split.boxes[..., 2:]) / 2
    true_centers = (truth[..., :2] + truth[..., 2:]) / 2
    err = np.abs(centers - true_centers).max(axis=-1)  # (N, 2) px
    # whole, in view and labelled: within the body's tilt of the flat projection (a 2° pitch
    # about the rear axle lifts the stop button 1.6 cm: up to ~5 px near the station); the
    # untilted labels are tested to 1 px in test_mujoco_camera.py
    ok = whole[:, None] & split.present
    assert ok.sum() >= 20
    assert np.median(err[ok]) < 2.0 and err[ok].max() < 6.0, f"label errors {np.sort(err[ok])}"


def test_same_seed_same_dataset(dataset, tmp_path):
    again = tmp_path / "again"
    assert main(["dataset", "--style", "mujoco", "--n", "30", "--out", str(again), "--seed", "4",
                 "--quiet"]) == 0  # fmt: skip
    for name in ("images/val/val_000001.png", "labels/train/train_000007.txt"):
        assert (again / name).read_bytes() == (dataset / name).read_bytes(), name



def test_frames_are_lit_over_a_whole_day_dusk_darker_than_noon():
    """The light of a whole day (`mowerlib.sim.daylight`): frames at dusk are darker than
    in daytime, still labelled from the segmentation; a set sun lights nothing directly."""
    from mowerlib.sim.daylight import DAYTIME, DUSK, WHOLE_DAY, draw_light
    from mowerlib.world.mujoco.dataset import MujocoDatasetConfig, MujocoFrames

    assert MujocoDatasetConfig().daylight == WHOLE_DAY
    pose, brightness = (0.0, 0.6, 0.0), {}
    for name, light in (("day", DAYTIME), ("dusk", DUSK)):
        frames = MujocoFrames(config=MujocoDatasetConfig(daylight=light, leaf_probability=0.0))
        try:
            shots = []
            for k in range(6):
                shots.append(frames.render(pose, np.random.default_rng(k), 0))
                sun = frames.scenes[0][0].model.light_diffuse[0]
                set_sun = draw_light(np.random.default_rng(k), light).elevation_deg <= 0
                assert (sun == 0).all() == set_sun, (name, k, sun)
        finally:
            frames.close()
        assert all(present.all() for _, _, present in shots), name
        brightness[name] = np.median([np.median(image) for image, _, _ in shots])
    assert brightness["dusk"] < 0.6 * brightness["day"], brightness
