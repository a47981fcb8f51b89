"""The MuJoCo station camera is `Geometry`'s camera: segmentation labels agree with the
projection; frames render headless (EGL) and are deterministic byte for byte."""

import math
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, before MuJoCo loads
pytest.importorskip("mujoco")

from mowerlib.detect.dataset import DatasetConfig, sample_poses  # noqa: E402
from mowerlib.geometry import Geometry, GeometryConfig  # noqa: E402
from mowerlib.world.mujoco import (  # noqa: E402
    MujocoMower,
    SceneConfig,
    StationCamera,
    build_model,
    segmentation_boxes,
)

N_FRAMES = 200  # the acceptance's frame count


@pytest.fixture(scope="module")
def scene():
    return build_model()


@pytest.fixture(scope="module")
def camera(scene):
    cam = StationCamera(scene)
    yield cam
    cam.close()


def _projected_px(geometry: Geometry, pose) -> np.ndarray:
    cfg = geometry.config
    boxes = geometry.marker_boxes(np.asarray(pose))[0]  # (2, 4) normalized
    scale = np.array([cfg.image_width, cfg.image_height] * 2) / 2
    return (boxes + 1) * scale


def test_segmentation_labels_agree_with_the_projection_within_1_px(scene, camera):
    geometry = Geometry(scene.geometry)
    poses = sample_poses(3 * N_FRAMES, np.random.default_rng(5), DatasetConfig())
    inside = geometry.markers_in_view(poses, margin=4 * 2 / scene.geometry.image_width)
    poses = poses[inside][:N_FRAMES]
    assert len(poses) == N_FRAMES
    errors = []
    mower = MujocoMower(poses[0], scene, settle=False)
    for pose in poses:
        mower.place(pose, settle=False)
        boxes, present = camera.labels(mower.data)
        assert present.all(), f"a marker is missing from the segmentation at pose {pose}"
        truth = _projected_px(geometry, mower.pose)
        centers = (boxes[:, :2] + boxes[:, 2:]) / 2
        errors.append(np.abs(centers - (truth[:, :2] + truth[:, 2:]) / 2).max())
    errors = np.array(errors)
    assert errors.max() <= 1.0, (
        f"segmentation box centers differ from the projection by up to {errors.max():.3f} px "
        f"(median {np.median(errors):.3f}) over {N_FRAMES} frames; must be within 1 px"
    )


def test_settled_mower_on_the_ground_keeps_the_labels_within_1_px(scene, camera):
    geometry = Geometry(scene.geometry)
    for pose in [(0.0, 0.0, 0.0), (0.2, -0.2, math.radians(30)), (-0.1, 0.9, -0.2)]:
        mower = MujocoMower(pose, scene)  # settled by the physics: penetration, pitch
        boxes, _ = camera.labels(mower.data)
        truth = _projected_px(geometry, mower.pose)
        err = np.abs((boxes[:, :2] + boxes[:, 2:] - truth[:, :2] - truth[:, 2:]) / 2).max()
        assert err <= 1.0, f"settled at {mower.pose}: label centers off by {err:.3f} px"


def test_frames_are_the_configured_size_and_byte_for_byte_deterministic(scene, camera):
    mower = MujocoMower((0.1, 0.2, 0.3), scene)
    frame = camera.rgb(mower.data)
    cfg = scene.geometry
    assert frame.shape == (cfg.image_height, cfg.image_width, 3) and frame.dtype == np.uint8
    assert frame.std() > 10, f"the frame is nearly uniform (std {frame.std():.1f}): nothing drawn"
    other = StationCamera(build_model())
    again = other.rgb(MujocoMower((0.1, 0.2, 0.3), other.scene).data)
    other.close()
    assert frame.tobytes() == again.tobytes(), "the same scene and pose rendered differently"


def test_the_mower_moves_in_the_image_as_it_drives_toward_the_station(scene, camera):
    mower = MujocoMower((0.0, 0.0, 0.0), scene)
    before = camera.labels(mower.data)[0]
    for _ in range(10):
        mower.apply(0.2, 0.0)
    after = camera.labels(mower.data)[0]
    assert (after[:, 3] > before[:, 3]).all(), f"closer markers sit lower: {before} → {after}"


def test_other_resolution_and_textures_follow_the_configs():
    cfg = GeometryConfig(image_width=160, image_height=90)
    for texture in ("gravel", "noise"):
        small = build_model(cfg, scene=SceneConfig(ground_texture=texture))
        cam = StationCamera(small)
        mower = MujocoMower((0.0, 0.5, 0.0), small, settle=False)
        assert cam.rgb(mower.data).shape == (90, 160, 3)
        boxes, present = cam.labels(mower.data)
        truth = _projected_px(Geometry(cfg), mower.pose)
        assert present.all() and np.abs(boxes - truth).max() < 2.0, f"{texture}: {boxes} vs {truth}"
        cam.close()


def test_segmentation_boxes_include_occlusion():
    seg = np.full((10, 20, 2), -1, dtype=np.int32)
    seg[2:5, 3:9] = (7, 5)  # marker 1's geom id 7 (object type 5: a geom)
    seg[3:4, 5:7] = (9, 5)  # something else in front of part of it
    seg[6:8, 10:12] = (8, 5)
    seg[8, 0] = (8, 1)  # a body of the same id is not the geom
    boxes, present = segmentation_boxes(seg, (7, 8))
    np.testing.assert_array_equal(boxes, [[3, 2, 9, 5], [10, 6, 12, 8]])
    assert present.all()
    seg[6:8, 10:12] = (9, 5)  # marker 2 fully hidden
    boxes, present = segmentation_boxes(seg, (7, 8))
    assert not present[1] and np.isnan(boxes[1]).all()
