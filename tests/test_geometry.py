import dataclasses
import math

import numpy as np
import pytest

from mowerlib.geometry import Geometry, GeometryConfig


def test_default_camera_matches_c270_field_of_view(geometry):
    hfov = 2 * math.degrees(math.atan(geometry.camera.tan_half_w))
    vfov = 2 * math.degrees(math.atan(geometry.camera.tan_half_h))
    assert hfov == pytest.approx(48.8, abs=0.1)
    assert vfov == pytest.approx(28.6, abs=0.1)


def test_start_grid_and_near_final_poses_keep_both_markers_in_view(
    geometry, start_grid_rad, near_final_rad
):
    for poses in (start_grid_rad, near_final_rad):
        boxes = geometry.marker_boxes(poses)  # (N, 2, 4)
        assert geometry.markers_in_view(poses).all()
        # and with room to spare: at least 5 px from every edge at 320×180
        margin_u = 5 * 2 / geometry.config.image_width
        margin_v = 5 * 2 / geometry.config.image_height
        assert boxes[..., 0].min() > -1 + margin_u and boxes[..., 2].max() < 1 - margin_u
        assert boxes[..., 1].min() > -1 + margin_v and boxes[..., 3].max() < 1 - margin_v


def test_target_pose_reads_centered_markers(geometry):
    u1, v1, u2, v2 = geometry.target_readings
    assert u1 == pytest.approx(0, abs=1e-12) and u2 == pytest.approx(0, abs=1e-12)
    # the front marker is nearer the camera, so lower in the image (larger v)
    assert v1 > v2


def test_lateral_offset_moves_markers_across_image(geometry):
    # camera looks toward −Y, so +X (the mower to the camera's left) reads u < 0
    left = geometry.marker_centers(np.array([0.1, 0.5, 0.0]))[0]
    assert left[0] < 0 and left[2] < 0


def test_batch_boxes_equal_quad_min_max_and_scalar_path(geometry, start_grid_rad):
    quads = geometry.marker_quads(start_grid_rad)  # (N, 2, 4, 2)
    expected = np.concatenate([quads.min(axis=2), quads.max(axis=2)], axis=-1)
    boxes = geometry.marker_boxes(start_grid_rad)
    np.testing.assert_allclose(boxes, expected, atol=1e-14)
    for pose, box in zip(start_grid_rad, boxes, strict=True):
        np.testing.assert_allclose(np.array(geometry.marker_boxes_one(*pose)).T, box, atol=1e-14)


def test_box_center_differs_from_projected_marker_center(geometry):
    # perspective: the box center of a turned, tilted quad is not the projected center point
    pose = np.array([0.2, -0.2, math.radians(30)])
    quad = geometry.marker_quads(pose)[0, 0]
    box_center = geometry.marker_centers(pose)[0, :2]
    assert np.abs(box_center - quad.mean(axis=0)).max() > 1e-4


def test_pose_estimate_recovers_envelope_from_noise_free_readings(
    geometry, start_grid_rad, near_final_rad
):
    rng = np.random.default_rng(0)
    random = np.column_stack(
        [rng.uniform(-0.3, 0.3, 300), rng.uniform(-0.3, 1.0, 300), rng.uniform(-0.6, 0.6, 300)]
    )
    poses = np.concatenate([start_grid_rad, near_final_rad, random])
    poses = poses[geometry.markers_in_view(poses)]
    estimate = geometry.estimate_pose(geometry.marker_centers(poses))
    err = np.abs(estimate - poses)
    assert err[:, :2].max() <= 1e-3  # ≤ 1 mm
    assert np.degrees(err[:, 2].max()) <= 0.1  # ≤ 0.1°
    assert err[:, :2].max() < 1e-9  # in fact to numerical precision


def test_pose_estimate_is_least_squares_under_noise(geometry):
    pose = np.array([0.05, 0.5, math.radians(10)])
    clean = geometry.marker_centers(pose)[0]
    noisy = clean + np.array([0.002, -0.001, -0.002, 0.001])
    est = geometry.estimate_pose(noisy)[0]
    resid_est = np.linalg.norm(geometry.marker_centers(est)[0] - noisy)
    resid_true = np.linalg.norm(clean - noisy)
    assert resid_est <= resid_true + 1e-12
    assert abs(est[0] - pose[0]) < 0.01 and abs(est[1] - pose[1]) < 0.03


def test_pose_estimate_marks_missing_readings_nan(geometry):
    readings = np.array([[np.nan, 0.1, 0.0, 0.1], list(geometry.target_readings)])
    est = geometry.estimate_pose(readings)
    assert np.isnan(est[0]).all()
    np.testing.assert_allclose(est[1], geometry.target_pose, atol=1e-9)


def test_pose_estimate_rejects_wrong_shape(geometry):
    with pytest.raises(ValueError, match=r"4 numbers.*shape \(1, 3\)"):
        geometry.estimate_pose([0.1, 0.2, 0.3])


def test_camera_mounting_error_shifts_readings():
    shifted = Geometry(dataclasses.replace(GeometryConfig(), camera_x_m=0.003, camera_yaw_deg=0.2))
    base = Geometry()
    pose = np.array([0.0, 1.0, 0.0])
    assert np.abs(shifted.marker_centers(pose) - base.marker_centers(pose)).max() > 1e-3


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("image_width", 3, "image_width must be an integer"),
        ("diagonal_fov_deg", 200.0, "diagonal_fov_deg"),
        ("camera_height_m", 0.2, "camera_height_m"),
        ("marker1_width_m", 0.0, "marker1_width_m"),
    ],
)
def test_geometry_config_rejects_bad_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        GeometryConfig(**{field: value})


def test_poses_of_wrong_shape_are_rejected(geometry):
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        geometry.marker_centers(np.zeros((2, 2)))
