import dataclasses
import json
import math

import cv2
import numpy as np
import pytest

from mowerlib.baselines import PController, PControllerConfig, tune_p_controller
from mowerlib.control import ControlConfig, ControlLoop, VideoCamera, run_closed_loop
from mowerlib.control.stages import (
    LatencyPrediction,
    MissingMarkers,
    ReadingGate,
    SlowZone,
    StopRule,
)
from mowerlib.core.kinematics import step_unicycle_one
from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.reality import (
    REALITY_PRESETS,
    RealityConfig,
    SimulatedMower,
    load_reality,
    mounted_camera,
)
from mowerlib.sim import ColorMarkerReader, DockingConfig
from mowerlib.sim.sensors import RenderedCamera, TruthReader

ACTIONS = DockingConfig().action_array
IDEAL = REALITY_PRESETS["ideal"]


def test_ideal_mower_is_the_exact_kinematics():
    mower = SimulatedMower((0.1, -0.1, 0.2), IDEAL, 0.2, np.random.default_rng(0))
    pose = (0.1, -0.1, 0.2)
    for v, w in [(0.1, 0.3), (0.2, -0.6), (0.05, 0.0)]:
        pose = step_unicycle_one(*pose, v, w, 0.2)
        assert mower.apply(v, w) == pytest.approx(pose, abs=1e-15)


def test_latency_delays_commands_and_stop_drains_them():
    reality = dataclasses.replace(IDEAL, latency_steps=2)
    mower = SimulatedMower((0.0, 0.0, 0.0), reality, 0.2, np.random.default_rng(0))
    assert mower.apply(0.1, 0.0) == (0.0, 0.0, 0.0)  # nothing yet
    assert mower.apply(0.1, 0.0) == (0.0, 0.0, 0.0)
    assert mower.apply(0.0, 0.0)[1] == pytest.approx(0.02)  # the first command arrives
    final = mower.stop()  # the second 0.1 m/s command is still in flight
    assert final[1] == pytest.approx(0.04)


def test_gain_error_noise_and_deadband():
    reality = dataclasses.replace(IDEAL, gain_error=0.05, deadband_m_s=0.02)
    gains = [SimulatedMower((0, 0, 0), reality, 0.2, np.random.default_rng(s)).gain_v
             for s in range(200)]  # fmt: skip
    assert 0.95 <= min(gains) and max(gains) <= 1.05 and np.std(gains) > 0.02
    mower = SimulatedMower((0, 0, 0), reality, 0.2, np.random.default_rng(0))
    assert mower.apply(0.015, 0.0) == (0.0, 0.0, 0.0)  # inside the deadband
    noisy = dataclasses.replace(IDEAL, velocity_noise=0.05)
    ys = [SimulatedMower((0, 0, 0), noisy, 0.2, np.random.default_rng(s)).apply(0.1, 0)[1]
          for s in range(300)]  # fmt: skip
    assert np.std(ys) / np.mean(ys) == pytest.approx(0.05, rel=0.25)


def test_reality_presets_files_and_errors(tmp_path):
    assert load_reality("ideal").latency_steps == 0 and load_reality("default").latency_steps == 1
    default = load_reality("default")
    assert default.gain_error >= 0.05 and default.velocity_noise >= 0.05
    assert default.heading_rate_noise >= 0.05 and default.camera_lateral_error_m >= 0.003
    assert default.camera_yaw_error_deg >= 0.2
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"latency_steps": 3, "reading_noise_px": 0.5}))
    custom = load_reality(path)
    assert custom.latency_steps == 3 and custom.reading_noise_px == 0.5
    assert custom.gain_error == default.gain_error
    path.write_text(json.dumps({"latency": 3}))
    with pytest.raises(ValueError, match=r"unknown fields \['latency'\]"):
        load_reality(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_reality(path)
    with pytest.raises(ValueError, match="one of \\['default', 'ideal'\\] or a JSON file"):
        load_reality("realistic")
    with pytest.raises(ValueError, match="velocity_noise must be a finite number ≥ 0, got -0.1"):
        RealityConfig(velocity_noise=-0.1)


def test_mounted_camera_error_is_bounded():
    reality = load_reality("default")
    for seed in range(50):
        cam = mounted_camera(GeometryConfig(), reality, np.random.default_rng(seed))
        assert abs(cam.camera_x_m) <= 0.003 and abs(cam.camera_yaw_deg) <= 0.2


def p_loop(**config):
    return ControlLoop(PController(ACTIONS), ACTIONS, Geometry(), config=ControlConfig(**config))


def test_p_controller_docks_through_the_loop_with_perfect_readings():
    for start in [(0.2, -0.2, 30.0), (-0.2, 0.2, -30.0), (0.0, 0.0, 15.0)]:
        pose = (start[0], start[1], math.radians(start[2]))
        mower = SimulatedMower(pose, IDEAL, 0.2, np.random.default_rng(0))
        truth = TruthReader(GeometryConfig(), IDEAL, seed=0)
        out = run_closed_loop(p_loop(assumed_latency_steps=0), mower, truth=truth)
        x, y, th = out.final_pose
        assert out.reason == "observed_y"
        assert abs(x) < 0.02 and abs(math.degrees(th)) < 3 and abs(y - 1.0) < 0.01


def test_loop_stops_on_observed_not_true_y():
    # the camera is really 5 cm further from the station than the software assumes, so the
    # observed Y is off: the loop must act on what it observes
    true_camera = dataclasses.replace(GeometryConfig(), camera_y_m=2.45)
    truth = TruthReader(true_camera, IDEAL, seed=0)
    loop = p_loop(stop_rule="paper", slow_zone_m=0.0, assumed_latency_steps=0)
    mower = SimulatedMower((0.0, 0.0, 0.0), IDEAL, 0.2, np.random.default_rng(0))
    out = run_closed_loop(loop, mower, truth=truth)
    observed = Geometry().estimate_pose(truth.read(out.final_pose))[0]
    assert out.reason == "observed_y" and observed[1] >= 1.0
    assert out.final_pose[1] > 1.03  # the true Y passed the line by about the offset


def test_predictive_stop_lands_nearer_the_line_with_latency():
    reality = dataclasses.replace(IDEAL, latency_steps=1)
    errors = {}
    for rule in ("paper", "predictive"):
        loop = p_loop(stop_rule=rule, slow_zone_m=0.0)
        mower = SimulatedMower((0.0, 0.013, 0.0), reality, 0.2, np.random.default_rng(0))
        out = run_closed_loop(loop, mower, truth=TruthReader(GeometryConfig(), IDEAL, 0))
        errors[rule] = abs(out.final_pose[1] - 1.0)
    assert errors["predictive"] < errors["paper"] and errors["predictive"] <= 0.02


def test_dropped_detections_stop_the_mower_safely():
    loop = p_loop(max_missed_in_row=4)
    good = Geometry().marker_centers(np.array([0.0, 0.0, 0.0]))[0]
    for _ in range(3):
        d = loop.step(readings=good)
        assert not d.stop and d.v > 0
    lost = np.full(4, np.nan)
    decisions = [loop.step(readings=lost) for _ in range(4)]
    assert all(not d.stop for d in decisions[:3])
    assert decisions[3].stop and decisions[3].reason == "markers_lost"
    assert decisions[3].v == 0 and decisions[3].omega == 0
    np.testing.assert_allclose(decisions[0].readings, good)  # held while missing
    with pytest.raises(RuntimeError, match="stopped"):
        loop.step(readings=good)


def test_one_missed_marker_holds_its_last_reading():
    loop = p_loop()
    good = Geometry().marker_centers(np.array([0.05, 0.1, 0.1]))[0]
    loop.step(readings=good)
    half = good.copy()
    half[2:] = np.nan
    d = loop.step(readings=half)
    assert d.missed == 1 and not d.stop
    np.testing.assert_allclose(d.readings, good)


def test_a_missing_marker_moves_with_the_executed_command():
    """With one marker missing, its stand-in reading is where the last pose carried through
    the command executed since puts it (latency L: the command sent L + 1 frames back)."""
    geometry = Geometry()
    for latency in (0, 1):
        loop = p_loop(assumed_latency_steps=latency, compensate_latency=False)
        held = ControlLoop(
            PController(ACTIONS),
            ACTIONS,
            geometry,
            config=ControlConfig(
                assumed_latency_steps=latency, compensate_latency=False, missing_marker="hold"
            ),
        )
        pose = (0.05, 0.1, 0.1)
        sent = []
        for _ in range(latency + 1):
            d = loop.step(readings=geometry.marker_centers(np.array(pose))[0])
            held.step(readings=geometry.marker_centers(np.array(pose))[0])
            sent.append((d.v, d.omega))
        assert sent[0][0] > 0  # the first command moves the mower
        executed = sent[-(latency + 1)]
        moved = step_unicycle_one(*pose, *executed, 0.2)
        true_now = geometry.marker_centers(np.array(moved))[0]
        half = true_now.copy()
        half[2:] = np.nan
        d = loop.step(readings=half)
        assert d.missed == 1 and not d.stop
        np.testing.assert_allclose(d.readings, true_now, atol=1e-9)  # exact: the model is exact
        stale = held.step(readings=half)
        np.testing.assert_allclose(
            stale.readings[2:], geometry.marker_centers(np.array(pose))[0][2:]
        )  # "hold" keeps the old reading
        assert np.abs(stale.readings[2:] - true_now[2:]).max() > 1e-3


def test_one_marker_missing_stops_later_than_both():
    good = Geometry().marker_centers(np.array([0.0, 0.0, 0.0]))[0]
    one = good.copy()
    one[:2] = np.nan
    for readings, limit in ((np.full(4, np.nan), 3), (one, 7)):
        loop = p_loop(max_missed_in_row=3, max_one_missed_in_row=7)
        loop.step(readings=good)
        decisions = [loop.step(readings=readings) for _ in range(limit)]
        assert not any(d.stop for d in decisions[:-1])
        assert decisions[-1].stop and decisions[-1].reason == "markers_lost"
    with pytest.raises(ValueError, match="max_one_missed_in_row"):
        ControlConfig(max_missed_in_row=5, max_one_missed_in_row=4)
    with pytest.raises(ValueError, match="missing_marker must be 'predict' or 'hold'"):
        ControlConfig(missing_marker="guess")


def test_loop_waits_without_moving_until_markers_are_seen():
    loop = p_loop(max_missed_in_row=3)
    d = loop.step(readings=np.full(4, np.nan))
    assert not d.stop and d.v == 0 and d.reason == "waiting_for_markers"


def test_loop_rejects_mismatched_policy_and_bad_input():
    class Small:
        n_actions = 5

        def act(self, obs):
            return 0

    with pytest.raises(ValueError, match="policy has 5 actions but the loop's action table has 21"):
        ControlLoop(Small(), ACTIONS)
    with pytest.raises(ValueError, match="stop_rule must be one of"):
        ControlConfig(stop_rule="eventually")
    loop = p_loop()
    with pytest.raises(ValueError, match="4 numbers"):
        loop.step(readings=[0.1, 0.2])
    with pytest.raises(ValueError, match="no reader"):
        loop.step(frame=np.zeros((180, 320, 3), np.uint8))


def test_loop_runs_on_a_video_file_with_a_color_reader(tmp_path):
    path = tmp_path / "approach.avi"
    camera = RenderedCamera("sim", GeometryConfig(), seed=0)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 5, (320, 180))
    for k in range(6):
        writer.write(camera.capture((0.0, 0.1 * k, 0.0))[..., ::-1])
    writer.release()
    video = VideoCamera(str(path))
    loop = ControlLoop(PController(ACTIONS), ACTIONS, reader=ColorMarkerReader())
    decisions = []
    while (frame := video.capture()) is not None:
        assert frame.shape == (180, 320, 3) and frame.dtype == np.uint8
        decisions.append(loop.step(frame=frame))
    video.close()
    assert len(decisions) == 6 and all(d.missed == 0 for d in decisions)
    ys = [d.observed_pose[1] for d in decisions]
    assert np.all(np.diff(ys) > 0.07)  # the observed pose follows the video
    with pytest.raises(FileNotFoundError):
        VideoCamera(str(tmp_path / "missing.avi"))


def test_field_camera_scene_is_fixed_within_a_trial():
    camera = RenderedCamera("field", GeometryConfig(), seed=3)
    a = camera.capture((0.0, 0.0, 0.0)).astype(int)
    b = camera.capture((0.0, 0.0, 0.0)).astype(int)
    assert np.abs(a - b).mean() < 1.0  # same scene; only sensor noise (none here) would differ


def test_p_controller_tuning_uses_random_starts_and_finds_working_gains():
    best, results = tune_p_controller(n_starts=60, k_lateral=(2.0, 10.0), k_heading=(-2.0, 6.0))
    assert len(results) == 4
    top = max(r["success_rate"] for r in results)
    assert top >= 0.95 and isinstance(best, PControllerConfig)


def test_an_implausible_reading_is_rejected_and_held():
    loop = p_loop()
    geometry = Geometry()
    good = geometry.marker_centers(np.array([0.05, 0.3, 0.1]))[0]
    loop.step(readings=good)
    flower = good.copy()
    flower[0] += 0.3  # the "stop button" jumps 48 px sideways: no rigid mower does that
    d = loop.step(readings=flower)
    assert loop.rejected == 1 and d.missed == 2 and not d.stop
    np.testing.assert_allclose(d.readings, good)
    far = geometry.marker_centers(np.array([0.05, 0.6, 0.1]))[0]  # consistent, but 30 cm away
    d = loop.step(readings=far)
    assert loop.rejected == 2
    near = geometry.marker_centers(np.array([0.05, 0.32, 0.1]))[0]
    d = loop.step(readings=near)
    assert loop.rejected == 2 and d.missed == 0


def test_a_wrong_first_reading_does_not_lock_out_the_right_ones():
    """At dusk a false detection taken as the first reading became the gate's reference, and
    every correct reading after it jumped too far: refused until the markers counted as
    lost. Three consistent readings the jump gate refused now replace the reference
    (`gate_reacquire_frames`); with 0 the old behaviour stops the mower."""
    geometry = Geometry()
    false = geometry.marker_centers(np.array([0.0, 0.9, 0.0]))[0]  # a mower at the station
    truth = [geometry.marker_centers(np.array([0.1, -0.15 + 0.02 * k, 0.05]))[0]
             for k in range(5)]
    loop = p_loop()
    loop.step(readings=false)
    decisions = [loop.step(readings=r) for r in truth]
    assert [d.missed for d in decisions] == [2, 2, 0, 0, 0] and not any(d.stop for d in decisions)
    assert loop.gate.reacquired == 1 and loop.rejected == 2
    np.testing.assert_allclose(decisions[2].observed_pose, [0.1, -0.11, 0.05], atol=1e-9)
    never = p_loop(gate_reacquire_frames=0)
    never.step(readings=false)
    stopped = [never.step(readings=r) for r in truth[:3]]
    assert stopped[-1].stop and stopped[-1].reason == "markers_lost"
    with pytest.raises(ValueError, match="gate_reacquire_frames must be an integer ≥ 0"):
        ControlConfig(gate_reacquire_frames=-1)


def test_inconsistent_refused_readings_never_replace_the_reference():
    """Readings refused for their jump that also disagree with each other (a detector
    jumping between false hits) keep the reference; so does the first reading's residual."""
    geometry = Geometry()
    gate = ReadingGate(geometry, ControlConfig())
    reference = np.array([0.0, 0.3, 0.0])
    for k in range(6):
        far = geometry.marker_centers(np.array([0.2 * (-1) ** k, 0.7, 0.0]))[0]  # ±20 cm
        assert not gate.check(far, reference)[0]
    assert gate.reacquired == 0 and gate.rejected == 6
    loop = p_loop()
    bad_first = geometry.marker_centers(np.array([0.0, 0.3, 0.0]))[0] + [0, 0, 0, 0.1]
    waiting = loop.step(readings=bad_first)  # 6 px off any rigid mower: not taken as the first
    assert waiting.reason == "waiting_for_markers" and loop.rejected == 1


# ---------------------------------------------------------------------- the stages one by one
def test_gate_rejects_a_reading_no_rigid_mower_explains_and_can_be_switched_off():
    geometry = Geometry()
    good = geometry.marker_centers(np.array([0.0, 0.3, 0.0]))[0]
    gate = ReadingGate(geometry, ControlConfig())
    passed, pose = gate.check(good, None)
    assert passed and np.allclose(pose, [0.0, 0.3, 0.0], atol=1e-9) and gate.rejected == 0
    # the logo 9 px lower than any rigid mower puts it (the fit's residual: 6 px > 4 px)
    bad = good + np.array([0.0, 0.0, 0.0, 0.1])
    assert not gate.check(bad, None)[0] and gate.rejected == 1
    shifted = good + np.array([0.3, 0.0, 0.0, 0.0])  # explained by a turned mower (2.3 px) ...
    assert gate.check(shifted, None)[0]
    assert not gate.check(shifted, pose)[0]  # ... that turned 39° in one frame: rejected
    off = ControlConfig(gate_residual_px=0, gate_jump_m=0, gate_turn_deg=0)
    assert not ReadingGate(geometry, off).enabled


def test_missing_markers_hold_or_predict_and_count_to_the_limits():
    geometry = Geometry()
    good = geometry.marker_centers(np.array([0.0, 0.0, 0.0]))[0]
    misses = MissingMarkers(geometry, ControlConfig(max_missed_in_row=2, max_one_missed_in_row=3))
    held, missed = misses.fill(good, np.zeros(4, bool), None)
    assert missed == 0 and np.array_equal(held, good) and not misses.lost
    one = np.array([True, True, False, False])
    moved = (0.0, 0.02, 0.0)
    held, missed = misses.fill(np.where(one, np.nan, good), one, moved)
    assert missed == 1 and np.allclose(held[:2], geometry.marker_centers(np.array(moved))[0][:2])
    misses.fill(np.where(one, np.nan, good), one, moved)
    assert not misses.lost
    misses.fill(np.where(one, np.nan, good), one, moved)
    assert misses.lost and misses.missed_total == 3  # three frames with one marker missing
    hold = MissingMarkers(geometry, ControlConfig(missing_marker="hold"))
    hold.fill(good, np.zeros(4, bool), None)
    assert np.array_equal(hold.fill(np.full(4, np.nan), np.ones(4, bool), moved)[0], good)


def test_latency_prediction_carries_the_pose_through_the_commands_in_flight():
    geometry = Geometry()
    prediction = LatencyPrediction(geometry, ControlConfig(assumed_latency_steps=2))
    pose = np.array([0.0, 0.5, 0.0])
    assert prediction.rest(pose) == (0.0, 0.5, 0.0) and prediction.in_flight == []
    for command in [(0.1, 0.0), (0.2, 0.0), (0.05, 0.0)]:
        prediction.record(*command)
    assert prediction.in_flight == [(0.2, 0.0), (0.05, 0.0)]  # the oldest one has run
    assert prediction.rest(pose)[1] == pytest.approx(0.5 + 0.04 + 0.01)
    assert prediction.moved(pose)[1] == pytest.approx(0.5 + 0.02)  # the executed (0.1, 0)
    readings = prediction.policy_readings(np.zeros(4), prediction.rest(pose))
    np.testing.assert_allclose(readings, geometry.marker_centers(np.array([0.0, 0.55, 0.0]))[0])
    plain = LatencyPrediction(geometry, ControlConfig(compensate_latency=False))
    plain.record(0.1, 0.0)
    assert np.array_equal(plain.policy_readings(np.ones(4), (0.0, 0.6, 0.0)), np.ones(4))


def test_slow_zone_keeps_the_steering_at_the_slowest_speed():
    zone = SlowZone(ACTIONS, ControlConfig(slow_zone_m=0.08, slow_zone_mode="keep_steering"))
    assert zone.applies(0.93) and not zone.applies(0.91)

    class Fast:
        def act(self, obs):
            return ACTIONS.tolist().index([0.2, 0.3])

    assert ACTIONS[zone.choose(Fast(), np.zeros(12), True)].tolist() == [0.05, 0.3]
    assert ACTIONS[zone.choose(Fast(), np.zeros(12), False)].tolist() == [0.2, 0.3]
    assert SlowZone(ACTIONS, ControlConfig(slow_zone_m=None)).length_m == pytest.approx(0.04)
    fast = ACTIONS.tolist().index([0.2, 0.3])
    assert zone.command(Fast(), np.zeros(12), True) == (ACTIONS.tolist().index([0.05, 0.3]),
                                                        0.05, 0.3)  # fmt: skip
    assert zone.command(Fast(), np.zeros(12), False) == (fast, 0.2, 0.3)


def test_slow_zone_keep_curvature_slows_the_policy_along_its_arc():
    zone = SlowZone(ACTIONS, ControlConfig(slow_zone_mode="keep_curvature"))

    class Picks:
        def __init__(self, action):
            self.action = ACTIONS.tolist().index(action)

        def act(self, obs):
            return self.action

    action, v, omega = zone.command(Picks([0.2, 0.3]), np.zeros(12), True)
    assert ACTIONS[action].tolist() == [0.2, 0.3]  # the policy's action, reported as chosen
    assert (v, omega) == (0.05, pytest.approx(0.075))  # ω/v = 1.5 rad/m, as the action's
    assert zone.command(Picks([0.1, -0.6]), np.zeros(12), True)[1:] == (0.05, pytest.approx(-0.3))
    assert zone.command(Picks([0.05, 0.6]), np.zeros(12), True)[1:] == (0.05, 0.6)  # already slow
    assert zone.command(Picks([0.2, 0.3]), np.zeros(12), False)[1:] == (0.2, 0.3)  # outside
    with pytest.raises(ValueError, match=r"slow_zone_mode must be one of .*'keep_curvature'.*"
                                         r"got 'curvature'"):  # fmt: skip
        ControlConfig(slow_zone_mode="curvature")


def test_stop_rules_paper_and_predictive():
    paper = StopRule(ControlConfig(stop_rule="paper"))
    assert paper.before_policy(np.array([0.0, 1.0, 0.0])) and not paper.after_policy((0, 2, 0), 0.1)
    predictive = StopRule(ControlConfig())
    assert not predictive.before_policy(np.array([0.0, 1.2, 0.0]))
    assert predictive.after_policy((0.0, 0.995, 0.0), 0.05)  # one more 1 cm step overshoots more
    assert not predictive.after_policy((0.0, 0.985, 0.0), 0.05)
