"""The closed-loop runner of `mowerlib.evaluate` (issue: closed-loop docking)."""

import dataclasses
import json

import numpy as np
import pytest

from mowerlib.baselines import PController
from mowerlib.cli import main
from mowerlib.control import ControlConfig
from mowerlib.evaluate import LoopSetup, protocol_trials, run, run_protocol, table1
from mowerlib.reality import load_reality
from mowerlib.sim import DockingConfig

DOCKING = DockingConfig()
P = PController(DOCKING.action_array)
IDEAL = load_reality("ideal")


def test_loop_with_ideal_world_and_paper_rule_equals_the_training_env_runner(
    loop_equals_vector_env,
):
    loop_equals_vector_env(P, P.act)


def test_same_seed_gives_the_same_table_byte_for_byte(tmp_path):
    for name in ("a", "b"):
        run("random", "kinematic", P, reality="default", seed=3, n_trials=12,
            out_dir=tmp_path / name)  # fmt: skip
    for name in ("table1.csv", "trials.csv", "table1.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    other = run("random", "kinematic", P, reality="default", seed=4, n_trials=12).summary
    first = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert other["table1"] != first["table1"]  # the seed matters


def test_repeats_of_a_start_differ_by_seed_under_the_reality_model():
    results = run_protocol(P, "paper90", runner="loop", setup=LoopSetup())
    by_start = {}
    for r in results:
        key = (r.trial.start_x_m, r.trial.start_y_m, r.trial.start_theta_deg)
        by_start.setdefault(key, []).append(r.final_x_m)
    assert len(by_start) == 45 and all(len(v) == 2 for v in by_start.values())
    assert sum(v[0] != v[1] for v in by_start.values()) >= 40


def test_dropped_detections_stop_the_trials_safely():
    lossy = dataclasses.replace(IDEAL, drop_probability=0.9)
    results = run_protocol(P, "random", runner="loop", setup=LoopSetup(reality=lossy),
                           n_trials=5)  # fmt: skip
    assert all(r.end == "failed" for r in results)  # markers lost → the loop stopped the mower
    assert all(r.steps <= 10 for r in results)


def test_detector_in_the_loop_runs_on_rendered_frames():
    from mowerlib.sim import ColorMarkerReader

    setup = LoopSetup(detector=ColorMarkerReader(), style="sim", reality=IDEAL,
                      control=ControlConfig(assumed_latency_steps=0))  # fmt: skip
    results = run_protocol(P, "random", runner="loop", setup=setup, n_trials=3)
    assert all(r.end == "docked" for r in results)
    assert max(abs(r.x_error_cm) for r in results) < 3.0


def test_random_protocols_and_their_errors():
    trials = protocol_trials("random", seed=1, n=200)
    xs = np.array([t.start_x_m for t in trials])
    assert len(trials) == 200 and xs.min() >= -0.2 and xs.max() <= 0.2
    wide = protocol_trials("random-wide", seed=1, n=200)
    assert max(abs(t.start_theta_deg) for t in wide) > 30
    with pytest.raises(ValueError, match="unknown protocol 'paper45'"):
        protocol_trials("paper45")
    with pytest.raises(ValueError, match="exactly 90 trials"):
        protocol_trials("paper90", n=10)
    with pytest.raises(ValueError, match="transport must be one of"):
        LoopSetup(transport="carrier-pigeon")


def test_metrics_match_hand_computed_values():
    results = run_protocol(P, "random", runner="loop", setup=LoopSetup(), n_trials=6)
    x = np.array([r.final_x_m * 100 for r in results])
    t = table1(results)
    assert t["max_abs"]["x_cm"] == pytest.approx(np.abs(x).max())
    assert t["mae"]["x_cm"] == pytest.approx(np.abs(x).mean())
    assert t["rmse"]["x_cm"] == pytest.approx(np.sqrt((x**2).mean()))


def test_cli_evaluate_writes_tables_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "ev"
    assert main(["evaluate", "--controller", "p-controller", "--reality", "default",
                 "--protocol", "random", "--n", "4", "--out", str(out)]) == 0  # fmt: skip
    for name in ("trials.csv", "table1.csv", "table1.md", "table1.tex", "summary.json"):
        assert (out / name).stat().st_size > 0
    assert "(3.800)" in (out / "table1.md").read_text()  # the paper's figures beside ours
    assert main(["evaluate", "--controller", "p-controller", "--reality", "mars",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "reality must be one of" in capsys.readouterr().err
    assert main(["evaluate", "--controller", "p-controller", "--protocol", "nope",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "unknown protocol 'nope'" in capsys.readouterr().err


def test_readings_that_no_longer_give_a_pose_stop_the_mower_not_the_loop(monkeypatch):
    """A marker held through many misses can be predicted so far out of view that the pose
    from it is not finite (found with max_missed_in_row=10 on the field detector): the loop
    stops the mower as for lost markers, instead of raising from the policy on NaN."""
    from mowerlib.control import ControlLoop
    from mowerlib.geometry import Geometry

    docking = DockingConfig()
    geometry = Geometry(docking.geometry)
    loop = ControlLoop(PController(docking.action_array), docking.action_array, geometry)
    readings = geometry.marker_centers(np.array([0.0, 0.5, 0.0]))[0]
    first = loop.step(readings=readings)
    assert not first.stop
    monkeypatch.setattr(loop.prediction, "policy_readings",
                        lambda held, rest: np.full(4, np.nan))  # fmt: skip
    decision = loop.step(readings=readings)
    assert decision.stop and decision.reason == "markers_lost"
    assert (decision.v, decision.omega) == (0.0, 0.0)


@pytest.mark.parametrize("control", [ControlConfig(), ControlConfig.plain()],
                         ids=["default", "plain"])  # fmt: skip
def test_a_complete_reading_no_pose_explains_is_a_miss_not_a_stop(control, recwarn):
    """A false detection far off the mower (seen at dusk) gives four finite numbers that no
    pose explains: the loop holds the last reading and goes on, gate on or off, counting it,
    where it used to stop the mower as if the markers were lost (and print NaN warnings)."""
    from mowerlib.control import ControlLoop
    from mowerlib.geometry import Geometry

    docking = DockingConfig()
    geometry = Geometry(docking.geometry)
    unposed = np.array([0.27392337, -0.46042657, -0.91805295, -0.96694473])
    assert not np.isfinite(geometry.estimate_pose(unposed)).any()
    loop = ControlLoop(P, docking.action_array, geometry, config=control)
    good = geometry.marker_centers(np.array([0.02, 0.5, 0.05]))[0]
    first = loop.step(readings=good)
    held = loop.step(readings=unposed)
    assert not first.stop and not held.stop and held.missed == 2 and held.v > 0
    np.testing.assert_array_equal(held.readings, good)
    assert loop.unposed == 1 and loop.missed_total == 2
    assert not loop.step(readings=good).stop
    # the first reading of a run, with nothing to hold: the loop waits, it does not move
    loop.reset()
    waiting = loop.step(readings=unposed)
    assert not waiting.stop and waiting.reason == "waiting_for_markers" and waiting.v == 0.0
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
