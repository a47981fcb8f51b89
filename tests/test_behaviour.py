"""The docking behaviour: contact, retries from the staging pose, detection timeout,
undocking, abort — with the trained agent, the reality model and the simulated mower."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from mowerlib.agent import Policy
from mowerlib.control import ControlConfig, ControlLoop
from mowerlib.control.behaviour import BehaviourConfig, DockingBehaviour
from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.reality import REALITY_PRESETS, SimulatedMower
from mowerlib.results import PROJECT_ROOT
from mowerlib.sim.sensors import TruthReader
from mowerlib.station import ChargingContact

AGENT = PROJECT_ROOT / "results" / "agent.pt"
REALITY = REALITY_PRESETS["default"]


@pytest.fixture(scope="module")
def policy():
    return Policy.load(AGENT)


START = (0.1, -0.1, math.radians(20))


def setting(policy, start=START, seed=3, camera=None):
    loop = ControlLoop(policy, policy.action_table, Geometry(GeometryConfig()), None,
                       ControlConfig())  # fmt: skip
    mower = SimulatedMower(start, REALITY, 0.2, np.random.default_rng(seed))
    sensor = TruthReader(camera or GeometryConfig(), REALITY, seed=seed)
    return loop, mower, sensor


def test_the_contact_closes_only_on_the_pads():
    c = ChargingContact()
    assert c.closed((0.0, 1.0, 0.0)) and c.closed((0.019, 0.985, math.radians(2.9)))
    assert not c.closed((0.021, 1.0, 0.0)) and not c.closed((0.0, 1.0, math.radians(3.1)))
    assert not c.closed((0.0, 0.97, 0.0)) and not c.closed((0.0, 1.06, 0.0))


def test_a_docking_that_charges_first_time(policy):
    loop, mower, sensor = setting(policy)
    feedback = []
    r = DockingBehaviour(loop, on_feedback=feedback.append).dock(mower, sensor)
    assert r.success and r.error_code == "none" and r.retries == 0
    assert ChargingContact().closed(r.final_pose)
    states = [f.state for f in feedback]
    assert states[0] == "waiting" and "approach" in states and states[-2:] == ["charging",
                                                                                "done"]
    assert r.elapsed_s == pytest.approx(feedback[-1].elapsed_s) and 2 < r.elapsed_s < 60


def test_a_missed_contact_is_retried_from_the_staging_pose(policy):
    """The pads answer only on the second arrival (as dirty pads might): the behaviour
    reverses to the staging pose, approaches again and charges."""
    loop, mower, sensor = setting(policy)
    arrivals = []

    def charging(plant):
        if not arrivals or arrivals[-1] != len(plant.trajectory):
            arrivals.append(len(plant.trajectory))
        return len(set(arrivals)) >= 2 and ChargingContact().closed(plant.pose)

    feedback = []
    r = DockingBehaviour(loop, charging=charging, on_feedback=feedback.append).dock(mower,
                                                                                   sensor)
    assert r.success and r.retries == 1 and len(r.approaches) == 2
    ys = [p[1] for p in r.trajectory]
    first_stop = ys.index(max(ys[: len(r.approaches[0].trajectory)]))
    # after the first arrival it went back to the staging pose (0.4 m) before coming again
    assert min(ys[first_stop:]) == pytest.approx(0.4, abs=0.05)
    assert "retry" in [f.state for f in feedback]


def test_a_camera_that_puts_it_off_the_pads_ends_camera_moved(policy):
    """A camera installed 4 cm to the side: every approach ends 4 cm off the axis, off the
    pads, though the camera puts the mower on them; after the retries the result says the
    camera moved (with the camera check off: failed_to_charge)."""
    shifted = GeometryConfig(camera_x_m=0.04)
    for share, code in ((0.5, "camera_moved"), (0.0, "failed_to_charge")):
        loop, mower, sensor = setting(policy, camera=shifted)
        config = BehaviourConfig(max_retries=1, camera_check_share=share)
        r = DockingBehaviour(loop, config).dock(mower, sensor)
        assert not r.success and r.error_code == code and r.retries == 1, r.detail
        assert abs(r.final_pose[0]) > 0.02 and not r.charging
    assert "mowerlib calibrate" not in r.detail and "no contact after 1 retries" in r.detail


class Blind:
    """A camera that sees no marker (a cover over the lens)."""

    def observe(self, pose):
        return {"readings": np.full(4, np.nan)}


def test_no_markers_ends_failed_to_detect_after_the_timeout(policy):
    loop, mower, _ = setting(policy)
    r = DockingBehaviour(loop, BehaviourConfig(detect_timeout_s=3.0)).dock(mower, Blind())
    assert r.error_code == "failed_to_detect" and "3.0 s" in r.detail
    assert "both markers missing" in r.detail and "readings without frames" in r.detail
    assert r.elapsed_s == pytest.approx(3.0, abs=0.21)
    assert mower.pose == mower.trajectory[0]  # it never moved


class Frames:
    """A camera whose every frame is one grey level (with a little noise): no mower in it."""

    def __init__(self, level):
        self.rng, self.level = np.random.default_rng(0), level

    def observe(self, pose):
        noise = self.rng.normal(0, 2, (180, 320, 3))
        return {"frame": np.clip(self.level + noise, 0, 255).astype(np.uint8)}


@pytest.mark.parametrize("level, says", [(12, "the frames are dark (median brightness 12/255"),
                                         (245, "overexposed"), (120, "the light looks usable")])
def test_failed_to_detect_says_why_from_the_frames(policy, level, says):
    from mowerlib.detect.infer import MarkerDetector

    reader = MarkerDetector.load(PROJECT_ROOT / "results" / "detector-field.pt")
    loop = ControlLoop(policy, policy.action_table, Geometry(GeometryConfig()), reader,
                       ControlConfig())  # fmt: skip
    mower = SimulatedMower(START, REALITY, 0.2, np.random.default_rng(3))
    r = DockingBehaviour(loop, BehaviourConfig(detect_timeout_s=1.0)).dock(mower, Frames(level))
    assert r.error_code == "failed_to_detect" and says in r.detail, r.detail
    assert not r.success and mower.pose == mower.trajectory[0]


class Dropout:
    """The truth sensor, blind (both markers missing) for `frames` frames from frame `start`:
    a detector that loses the mower for a moment (seen at dusk)."""

    def __init__(self, sensor, start=6, frames=6):
        self.sensor, self.start, self.frames, self.n = sensor, start, frames, 0

    def observe(self, pose):
        self.n += 1
        if self.start <= self.n < self.start + self.frames:
            return {"readings": np.full(4, np.nan)}
        return self.sensor.observe(pose)


def test_an_approach_that_lost_the_markers_is_retried_where_it_stopped(policy):
    """Lost for six frames mid-approach: the loop stops the mower (markers_lost after three);
    the behaviour waits at rest, sees them again and approaches from there, as Nav2 retries.
    With no retries allowed, the same loss ends failed_to_control, saying so."""
    loop, mower, sensor = setting(policy)
    feedback = []
    r = DockingBehaviour(loop, on_feedback=feedback.append).dock(mower, Dropout(sensor))
    assert r.success and r.retries == 1 and len(r.approaches) == 2, r.detail
    assert r.approaches[0].reason == "markers_lost" and r.approaches[1].reason == "observed_y"
    lost_at = r.approaches[0].final_pose
    assert 0.0 < lost_at[1] < 0.9  # stopped on the way, well short of the line
    assert "retry" in [f.state for f in feedback]
    loop, mower, sensor = setting(policy)
    r = DockingBehaviour(loop, BehaviourConfig(max_retries=0)).dock(mower, Dropout(sensor))
    assert r.error_code == "failed_to_control" and r.detail == "markers_lost after 0 retries"
    assert mower.pose[1] == pytest.approx(lost_at[1], abs=1e-9)  # the same loss, at rest


def test_undock_reverses_to_the_staging_pose(policy):
    loop, mower, sensor = setting(policy)
    behaviour = DockingBehaviour(loop)
    assert behaviour.dock(mower, sensor).success
    r = behaviour.undock(mower, sensor)
    assert r.success and r.error_code == "none"
    assert math.dist(r.final_pose[:2], (0.0, 0.4)) < 0.05


def test_an_abort_stops_the_mower(policy):
    loop, mower, sensor = setting(policy)
    ticks = []
    r = DockingBehaviour(loop, should_abort=lambda: len(ticks) > 5,
                         on_feedback=ticks.append).dock(mower, sensor)  # fmt: skip
    assert r.error_code == "aborted" and not r.success
    pose = mower.pose
    mower.stop()
    assert mower.pose == pose  # at rest: nothing was in flight


def test_evaluate_behaviour_dock_reports_charging(tmp_path):
    out = tmp_path / "dock"
    run = subprocess.run([sys.executable, "-m", "mowerlib.cli", "evaluate", "--agent",
                          str(AGENT), "--behaviour", "dock", "--protocol", "random-wide",
                          "--n", "8", "--reality", "default", "--out", str(out)],
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runner"] == "behaviour:dock" and summary["n_trials"] == 8
    assert summary["charging_rate"] == 1.0 and summary["retries_mean"] == 0.0
    assert 2.0 < summary["time_to_charge_s"] < 60.0
    rows = (out / "docking.csv").read_text().splitlines()
    assert rows[0] == "trial,charged,error_code,retries,elapsed_s" and len(rows) == 9


def test_docking_trials_over_two_workers_equal_them_in_one_process(policy):
    """The behaviour's trials spread over worker processes are the trials run one after
    another here, bit for bit (each seeded by itself), in trial order."""
    import dataclasses

    from mowerlib.evaluate.docking import run_docking_trials
    from mowerlib.evaluate.setup import LoopSetup

    one = LoopSetup(reality=REALITY_PRESETS["default"], workers=1)
    rows = {}
    for workers in (1, 2):
        trials = run_docking_trials(policy, "random-wide", seed=4, n_trials=16,
                                    setup=dataclasses.replace(one, workers=workers))  # fmt: skip
        rows[workers] = [(d.result.row(), d.charged, d.error_code, d.retries, d.elapsed_s)
                         for d in trials]  # fmt: skip
    assert rows[1] == rows[2] and len(rows[1]) == 16
    assert [r[0]["trial"] for r in rows[2]] == list(range(16))
    assert len({r[0]["final_x_m"] for r in rows[1]}) > 12  # the trials differ among themselves
