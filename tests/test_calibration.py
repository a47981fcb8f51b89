"""Camera calibration: least squares on the marker readings at marked poses, the envelope,
camera files, and the loop's re-projection into the training camera."""

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from mowerlib.agent import Policy
from mowerlib.control import ControlConfig, ControlLoop, run_closed_loop
from mowerlib.control.calibration import (
    MARKED_POSES,
    calibrate_camera,
    check_envelope,
    load_camera_file,
)
from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.reality import REALITY_PRESETS, SimulatedMower
from mowerlib.results import PROJECT_ROOT
from mowerlib.sim.sensors import TruthReader

NOMINAL = GeometryConfig()
INSTALL = dataclasses.replace(NOMINAL, camera_height_m=0.85, camera_pitch_deg=22.0,
                              camera_yaw_deg=1.0, camera_x_m=0.01, diagonal_fov_deg=60.0)
IDEAL = REALITY_PRESETS["ideal"]


def readings_at_marked_poses(camera, frames=20, noise_px=0.0, seed=0):
    rng = np.random.default_rng(seed)
    g = Geometry(camera)
    per_px = np.array([2 / camera.image_width, 2 / camera.image_height] * 2)
    out = []
    for x, y, t in MARKED_POSES:
        exact = g.marker_centers(np.array([x, y, math.radians(t)]))[0]
        out.append(exact + rng.normal(0, noise_px, (frames, 4)) * per_px)
    return out


def test_exact_readings_give_back_the_installed_camera():
    cal = calibrate_camera(readings_at_marked_poses(INSTALL, frames=1))
    for name, value in cal.fields().items():
        assert value == pytest.approx(getattr(INSTALL, name), abs=1e-6), name
    assert cal.residual_px["max"] < 1e-6


def test_detector_like_noise_still_meets_the_tolerances():
    """0.35 px per reading, the field detector's median center error."""
    cal = calibrate_camera(readings_at_marked_poses(INSTALL, noise_px=0.35, seed=4))
    got = cal.camera
    assert abs(got.camera_height_m - INSTALL.camera_height_m) < 0.01
    assert abs(got.camera_x_m - INSTALL.camera_x_m) < 0.005
    for name in ("camera_pitch_deg", "camera_yaw_deg", "camera_roll_deg", "diagonal_fov_deg"):
        assert abs(getattr(got, name) - getattr(INSTALL, name)) < 0.3, name
    missed = readings_at_marked_poses(INSTALL, frames=5)
    missed[2][:4] = np.nan  # four frames without a detection: dropped, the fifth counts
    assert calibrate_camera(missed).frames[2] == 1
    missed[3][:] = np.nan
    with pytest.raises(ValueError, match="no complete reading at marked pose 3"):
        calibrate_camera(missed)


def test_the_envelope_and_camera_files(tmp_path):
    check_envelope(INSTALL)
    far = dataclasses.replace(NOMINAL, camera_pitch_deg=30.0, camera_x_m=0.2)
    with pytest.raises(ValueError, match=r"camera_x_m 0\.2 .*camera_pitch_deg 30"):
        check_envelope(far)
    path = calibrate_camera(readings_at_marked_poses(INSTALL, frames=1)).save(tmp_path / "c.json")
    assert load_camera_file(path).camera_height_m == pytest.approx(0.85)
    data = json.loads(path.read_text())
    data["camera"]["camera_zoom"] = 2
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="unknown fields"):
        load_camera_file(path)


def dock(camera_known, install, seed=5):
    """The trained agent, perfect readings through `install`; the loop estimates with
    `camera_known` and (when it is not the nominal one) re-projects for the policy."""
    policy = Policy.load(PROJECT_ROOT / "results" / "agent.pt")
    training = None if camera_known is NOMINAL else NOMINAL
    loop = ControlLoop(policy, policy.action_table, Geometry(camera_known), None,
                       ControlConfig(assumed_latency_steps=0), policy_geometry=training)
    mower = SimulatedMower((0.1, -0.1, math.radians(15)), IDEAL, 0.2,
                           np.random.default_rng(seed))  # fmt: skip
    return run_closed_loop(loop, mower, TruthReader(install, IDEAL, seed=seed))


def test_reprojection_docks_on_the_station_axis_with_a_calibrated_camera():
    shifted = dataclasses.replace(NOMINAL, camera_x_m=0.03, camera_yaw_deg=1.0)
    blind = dock(NOMINAL, shifted)  # the software assumes the nominal camera
    known = dock(shifted, shifted)  # it knows the installed one (a camera file)
    assert blind.reason == known.reason == "observed_y"
    assert abs(blind.final_pose[0]) > 0.02  # docked on the camera's axis, not the station's
    assert abs(known.final_pose[0]) < 0.01 and abs(math.degrees(known.final_pose[2])) < 2


def test_calibrate_command_renders_an_install_and_writes_the_file(tmp_path):
    install = tmp_path / "install.json"
    install.write_text(json.dumps({"camera_height_m": 0.83, "camera_pitch_deg": 21.0}))
    out = tmp_path / "camera.json"
    run = subprocess.run([sys.executable, "-m", "mowerlib.cli", "calibrate", "--render-install",
                          str(install), "--out", str(out), "--style", "sim", "--detector",
                          "color", "--frames", "2"], capture_output=True, text=True,
                         timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    camera = load_camera_file(out)
    assert camera.camera_height_m == pytest.approx(0.83, abs=0.01)
    assert camera.camera_pitch_deg == pytest.approx(21.0, abs=0.3)


def test_dock_takes_a_camera_file(tmp_path):
    import argparse

    from mowerlib.mqtt.dock import _build_loop, add_dock_arguments

    path = calibrate_camera(readings_at_marked_poses(INSTALL, frames=1)).save(tmp_path / "c.json")
    parser = argparse.ArgumentParser()
    add_dock_arguments(parser)
    base = ["--camera", "0", "--broker", "127.0.0.1:1", "--detector", "color", "--agent",
            "p-controller"]  # fmt: skip
    loop, _ = _build_loop(parser.parse_args([*base, "--camera-file", str(path)]))
    assert loop.geometry.config.camera_height_m == pytest.approx(0.85)
    assert loop.policy_geometry.config == NOMINAL  # the training camera, for re-projection
    plain, _ = _build_loop(parser.parse_args(base))
    assert plain.policy_geometry is None and plain.geometry.config == NOMINAL
    assert plain.config.max_missed_in_row == ControlConfig().max_missed_in_row
    patient, _ = _build_loop(parser.parse_args([*base, "--max-missed-in-row", "5"]))
    assert patient.config.max_missed_in_row == 5
    with pytest.raises(ValueError, match="max_missed_in_row must be ≥ 1, got 0"):
        _build_loop(parser.parse_args([*base, "--max-missed-in-row", "0"]))
