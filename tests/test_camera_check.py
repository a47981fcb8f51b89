"""The docking behaviour's camera check (issue 28, finding 14): a camera installed off
nominal and not calibrated, or knocked after calibration, ends `camera_moved` naming
`mowerlib calibrate`, in process, in the evaluation's counts and in the MQTT DockResult;
a nominal or calibrated camera never does."""

import dataclasses
import json
import math
import subprocess
import sys
import threading
import time

import paho.mqtt.client as mqtt
import pytest

from mowerlib.agent import Policy
from mowerlib.baselines import PController
from mowerlib.control import ControlConfig, ControlLoop
from mowerlib.control.behaviour import ERROR_CODES, BehaviourConfig, DockingBehaviour
from mowerlib.core import DockingConfig
from mowerlib.evaluate import LoopSetup, run
from mowerlib.evaluate.docking import docking_stats, run_docking_trials
from mowerlib.geometry import GeometryConfig
from mowerlib.mqtt import ControllerClient, MosquittoBroker, MowerNode, MowerNodeConfig
from mowerlib.mqtt.broker import find_mosquitto
from mowerlib.mqtt.docking import DockingService, request_dock
from mowerlib.mqtt.schema import DOCK_ERROR_CODES, encode, parse_dock_result
from mowerlib.reality import REALITY_PRESETS
from mowerlib.results import PROJECT_ROOT
from mowerlib.sim.sensors import TruthReader

AGENT = PROJECT_ROOT / "results" / "agent.pt"
DEFAULT = REALITY_PRESETS["default"]
NOMINAL = GeometryConfig()
YAWED = dataclasses.replace(NOMINAL, camera_yaw_deg=2.0)  # docks ~5 cm off when unknown
# the calibration benchmark's install (benchmarks/calibration.py): 3.6 cm off on average
INSTALL = dataclasses.replace(NOMINAL, camera_height_m=0.85, camera_pitch_deg=22.0,
                              camera_yaw_deg=1.0, camera_x_m=0.01, diagonal_fov_deg=60.0)


@pytest.fixture(scope="module")
def policy():
    return Policy.load(AGENT)


def codes(policy, protocol, n=None, **setup):
    trials = run_docking_trials(policy, protocol, n_trials=n,
                                setup=LoopSetup(reality=DEFAULT, **setup))  # fmt: skip
    return docking_stats(trials)["error_codes"], trials


def test_the_code_is_on_the_wire():
    assert "camera_moved" in DOCK_ERROR_CODES and ERROR_CODES is DOCK_ERROR_CODES
    assert "mowerlib calibrate" in DOCK_ERROR_CODES["camera_moved"]


def test_an_uncalibrated_off_nominal_camera_ends_camera_moved(policy):
    """Every trial reaches the line on the camera's estimate and misses the pads; the check
    says so on every one of 24 random starts from the paper's distribution (without the
    check they would read failed_to_charge)."""
    found, trials = codes(policy, "random", 24, install=YAWED)
    assert found == {"camera_moved": 24}, found
    assert all(abs(d.result.x_error_cm) > 2.0 and not d.charged for d in trials)
    assert all(d.result.end == "docked" for d in trials)  # at the line, not a control failure


def test_the_benchmark_install_ends_camera_moved_and_calibrated_it_does_not(policy):
    unknown, _ = codes(policy, "random-wide", 30, install=INSTALL)
    assert unknown.get("camera_moved", 0) >= 28 and set(unknown) <= {"camera_moved",
                                                                    "failed_to_charge"}, unknown
    calibrated, _ = codes(policy, "random-wide", 30, install=INSTALL, camera=INSTALL)
    assert calibrated == {"none": 30}, calibrated


def test_a_camera_knocked_after_calibration_ends_camera_moved(policy):
    """The camera file says INSTALL; the camera has since turned 2° further."""
    knocked = dataclasses.replace(INSTALL, camera_yaw_deg=INSTALL.camera_yaw_deg + 2.0)
    found, _ = codes(policy, "random-wide", 20, install=knocked, camera=INSTALL)
    assert found == {"camera_moved": 20}, found


def test_no_false_alarm_with_a_nominal_camera(policy):
    """The default reality (its ±3 mm, ±0.2° mounting error drawn per run): 90 paper starts
    and 100 random-wide ones, two mounting draws; not one camera_moved."""
    runs = [codes(policy, "paper90"), codes(policy, "random-wide", 100)]
    counted = sum(len(trials) for _, trials in runs)
    alarms = sum(found.get("camera_moved", 0) for found, _ in runs)
    assert (counted, alarms) == (190, 0), [found for found, _ in runs]
    assert all(found == {"none": len(trials)} for found, trials in runs)


def test_the_evaluation_counts_it_and_names_the_fix(policy, tmp_path):
    summary = run("random-wide", "kinematic", policy, behaviour="dock", n_trials=6,
                  out_dir=tmp_path, reality=DEFAULT, install=YAWED).summary
    assert summary["error_codes"] == {"camera_moved": 6} and summary["charging_rate"] == 0.0
    rows = (tmp_path / "docking.csv").read_text().splitlines()[1:]
    assert [r.split(",")[2] for r in rows] == ["camera_moved"] * 6


def test_evaluate_behaviour_dock_with_an_install_file_says_camera_moved(tmp_path):
    """`mowerlib evaluate --behaviour dock --install FILE` (no camera file): every trial
    camera_moved, counted in summary.json, and the command names the fix."""
    install = tmp_path / "install.json"
    install.write_text(json.dumps({"camera_yaw_deg": 2.0}))
    out = tmp_path / "dock"
    done = subprocess.run([sys.executable, "-m", "mowerlib.cli", "evaluate", "--agent",
                           str(AGENT), "--behaviour", "dock", "--protocol", "random-wide", "--n",
                           "4", "--reality", "default", "--install", str(install), "--out",
                           str(out)], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error_codes"] == {"camera_moved": 4} and summary["charging_rate"] == 0.0
    assert "camera_moved in 4 trials" in done.stdout and "mowerlib calibrate" in done.stdout


def test_the_rule_both_ways(policy):
    """The contact closed though the camera puts the mower 5 cm off (beyond 1.5 of the
    pads' reach), or open at every arrival though the camera puts it on the pads: moved.
    A camera that itself sees the miss (1 reach out) is failed_to_charge's, not moved."""
    loop = ControlLoop(policy, policy.action_table, NOMINAL, None, ControlConfig())
    b = DockingBehaviour(loop)
    assert b.reach((0.02, 1.0, 0.0)) == pytest.approx(1.0)
    assert b.reach((0.0, 0.98, math.radians(1.5))) == pytest.approx(1.0)
    said = b.camera_check(True, [(0.05, 1.0, 0.0)])
    assert said.startswith("camera_moved: run `mowerlib calibrate`") and "X +5.0 cm" in said
    assert b.camera_check(True, [(0.01, 1.0, 0.0)]) == ""
    assert "never closed" in b.camera_check(False, [(0.004, 1.01, 0.01)] * 3)
    assert "at 1 of 2 arrivals" in b.camera_check(False, [(0.02, 1.0, 0.0), (0.004, 1.01, 0.0)])
    assert b.camera_check(False, [(0.02, 1.0, 0.0), (0.015, 1.0, 0.0)]) == ""  # it saw a miss
    off = DockingBehaviour(loop, BehaviourConfig(camera_check_share=0.0))
    assert off.camera_check(False, [(0.0, 1.0, 0.0)]) == ""
    with pytest.raises(ValueError, match="camera_check_share must be in"):
        BehaviourConfig(camera_check_share=1.0)


def wait_until(predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.01)
    return predicate()


def test_the_mqtt_dock_result_carries_camera_moved():
    """Over a real Mosquitto: the station's camera turned 2° since the software last knew
    it; the mower asks to dock; the DockResult says camera_moved and names the fix."""
    find_mosquitto()
    ideal = REALITY_PRESETS["ideal"]
    actions = DockingConfig().action_array
    results = []
    with MosquittoBroker() as broker:
        config = MowerNodeConfig(mower_id="cam", mode="realtime", reality=ideal,
                                 start_pose=(0.05, 0.3, math.radians(5)), max_age_s=2.0)
        node = MowerNode(broker.endpoint("mower", "cam"), config).start()
        watcher = broker.endpoint("operator", "cam")  # the operator's view of the result
        client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, protocol=mqtt.MQTTv5)
        client.username_pw_set(watcher.username, watcher.password)
        client.on_connect = lambda c, *a: c.subscribe("mower/cam/dock/result", qos=1)
        client.on_message = lambda c, u, m: results.append(parse_dock_result(m.payload))
        client.connect(watcher.host, watcher.port)
        client.loop_start()
        ctl = ControllerClient(broker.endpoint("controller", "cam"), "cam").connect()
        sensor = TruthReader(YAWED, ideal, seed=0)

        def run_behaviour(action, plant, on_feedback, should_abort):
            loop = ControlLoop(PController(actions), actions)
            behaviour = DockingBehaviour(loop, BehaviourConfig(max_retries=0),
                                         charging=lambda p: p.charging, on_feedback=on_feedback,
                                         should_abort=should_abort)  # fmt: skip
            return behaviour.dock(plant, sensor)

        service = DockingService(ctl, run_behaviour)
        stop = threading.Event()
        server = threading.Thread(target=service.serve, args=(stop, 1), daemon=True)
        server.start()
        try:
            assert wait_until(lambda: node.sessions.current == ctl.session)
            rid = request_dock(node)
            assert wait_until(lambda: results, 60), "no result"
            result = results[-1]
            assert result.request_id == rid and not result.success
            assert result.error_code == "camera_moved", result.detail
            assert "mowerlib calibrate" in result.detail
            assert not ctl.last_state.charging and abs(node.drive.pose[0]) > 0.02
            assert parse_dock_result(encode(result)).error_code == "camera_moved"
        finally:
            stop.set()
            server.join(10)
            ctl.close()
            client.disconnect()
            client.loop_stop()
            node.close()
