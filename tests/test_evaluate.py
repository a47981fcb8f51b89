"""The trial runner: the paper90 grid, runners, Table I metrics and the files written."""

import csv
import json
import math

import numpy as np
import pytest
import torch

from mowerlib.agent.checkpoint import Policy
from mowerlib.agent.network import QNetwork, observation_normalization
from mowerlib.evaluate import (
    Trial,
    TrialResult,
    paper90_trials,
    protocol_trials,
    run,
    run_protocol,
    success_rate,
    table1,
    write_results,
)
from mowerlib.evaluate.metrics import distinct_trials
from mowerlib.geometry import Geometry
from mowerlib.sim import DockingConfig

STRAIGHT_FAST = 17  # (0.2 m/s, 0 rad/s)


def test_paper90_has_every_grid_pose_exactly_twice_with_own_seeds():
    trials = paper90_trials(seed=3)
    assert len(trials) == 90
    poses = [(t.start_x_m, t.start_y_m, t.start_theta_deg) for t in trials]
    expected = {
        (x, y, th)
        for x in (-0.2, 0.0, 0.2)
        for y in (-0.2, 0.0, 0.2)
        for th in (-30.0, -15.0, 0.0, 15.0, 30.0)
    }
    assert set(poses) == expected and len(expected) == 45
    assert all(poses.count(p) == 2 for p in expected)
    assert sorted(t.repeat for t in trials) == [0] * 45 + [1] * 45
    assert len({t.seed for t in trials}) == 90
    assert [t.index for t in trials] == list(range(90))
    assert protocol_trials("paper90", seed=3) == trials


def test_unknown_protocol_and_runner_are_clear_errors():
    with pytest.raises(ValueError, match=r"unknown protocol 'paper45'.*paper90"):
        protocol_trials("paper45")
    with pytest.raises(ValueError, match=r"unknown runner 'mqtt'.*single.*vector"):
        run_protocol(lambda obs: np.zeros(len(obs), int), runner="mqtt")


def _result(x_cm, y_cm, th_deg, end="docked"):
    t = Trial(0, 0.0, 0.0, 0.0, 0, 0)
    return TrialResult(t, x_cm / 100, 1.0 + y_cm / 100, th_deg, 10, end)


def test_table1_and_success_match_hand_computed_values():
    results = [_result(1.0, 2.0, -3.0), _result(-3.0, 0.0, 1.0), _result(0.0, -1.0, 8.0)]
    t = table1(results)
    assert t["max_abs"] == pytest.approx({"x_cm": 3.0, "y_cm": 2.0, "theta_deg": 8.0})
    assert t["mae"] == pytest.approx({"x_cm": 4 / 3, "y_cm": 1.0, "theta_deg": 4.0})
    assert t["rmse"]["x_cm"] == pytest.approx(math.sqrt(10 / 3))
    assert t["rmse"]["y_cm"] == pytest.approx(math.sqrt(5 / 3))
    assert t["rmse"]["theta_deg"] == pytest.approx(math.sqrt(74 / 3))
    # success: docked, |X| < 4 cm, |θ| < 7°: the third fails on θ
    assert [r.success for r in results] == [True, True, False]
    assert success_rate(results) == pytest.approx(2 / 3)
    assert not _result(0.0, 0.0, 0.0, end="failed").success
    assert not _result(4.0, 0.0, 0.0).success and _result(3.99, 0.0, 6.99).success


def test_straight_driving_keeps_x_and_theta_and_both_runners_agree():
    def straight(obs):
        obs = np.asarray(obs)
        return np.full(len(obs), STRAIGHT_FAST) if obs.ndim == 2 else STRAIGHT_FAST

    vec = run_protocol(straight, "paper90", runner="vector")
    single = run_protocol(straight, "paper90", runner="single")
    for a, b in zip(vec, single, strict=True):
        assert a.trial == b.trial and a.end == b.end and a.steps == b.steps
        assert a.final_x_m == pytest.approx(b.final_x_m, abs=1e-9)
        assert a.final_y_m == pytest.approx(b.final_y_m, abs=1e-9)
    heading_zero = [r for r in vec if r.trial.start_theta_deg == 0.0]
    assert len(heading_zero) == 18
    # the training env has no per-trial randomness: the grid's repeats are the same trial
    assert distinct_trials(vec) == 45 and len(vec) == 90
    for r in heading_zero:  # straight along +Y: X and θ unchanged, stop within one step of 1 m
        assert r.end == "docked"
        assert r.final_x_m == pytest.approx(r.trial.start_x_m, abs=1e-12)
        assert r.final_theta_deg == pytest.approx(0.0, abs=1e-12)
        assert 0.0 <= r.y_error_cm < 4.0 + 1e-9
        expected_steps = math.ceil((1.0 - r.trial.start_y_m) / 0.04 - 1e-9)
        assert r.steps == expected_steps


def test_write_results_files(tmp_path):
    results = [_result(1.0, 2.0, -3.0), _result(-3.0, 0.0, 1.0)]
    summary = write_results(results, tmp_path, {"protocol": "test"})
    assert summary["n_trials"] == 2 and summary["success_rate"] == 1.0
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["table1"]["mae"]["x_cm"] == pytest.approx(2.0)
    assert set(on_disk) >= {"success_rate", "n_trials", "table1", "protocol"}
    with open(tmp_path / "table1.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["error"] for r in rows] == ["max_abs", "mae", "rmse"]
    assert list(rows[0]) == ["error", "x_cm", "y_cm", "theta_deg"]
    assert float(rows[0]["x_cm"]) == pytest.approx(3.0)
    with open(tmp_path / "trials.csv") as fh:
        trials = list(csv.DictReader(fh))
    assert len(trials) == 2 and float(trials[1]["x_error_cm"]) == pytest.approx(-3.0)
    assert trials[0]["success"] == "1" and trials[0]["end"] == "docked"


def test_run_a_saved_agent_in_the_training_world(tmp_path):
    config = DockingConfig()
    mean, scale = observation_normalization(Geometry(config.geometry))
    net = QNetwork(config.action_array, mean, scale)
    with torch.no_grad():  # a network that always prefers (0.2 m/s, 0): Q = bias per action
        for p in net.parameters():
            p.zero_()
        net.action_head.weight[:] = torch.tensor([1.0, 0.0]).repeat(32, 1)  # favour high v
        net.final.weight[:] = 1.0
    policy = Policy(net, config)
    assert policy.act(np.zeros(12)) in (STRAIGHT_FAST - 3, STRAIGHT_FAST, STRAIGHT_FAST + 3)
    path = policy.save(tmp_path / "agent.pt")
    summary = run("paper90", "training", path, seed=1, out_dir=tmp_path / "eval").summary
    assert summary["n_trials"] == 90 and summary["protocol"] == "paper90"
    assert summary["n_distinct_trials"] == 45  # perfect readings: 45 starts, twice
    assert (tmp_path / "eval" / "trials.csv").exists()
    direct = run_protocol(policy.act, "paper90", seed=1)
    assert summary["table1"] == table1(direct)


def test_each_trial_is_placed_by_hand_within_a_centimetre_and_a_degree():
    """The default reality puts each trial's mower within ±1 cm and ±1° of its start, a
    new draw per trial (so the paper grid's two repeats of a start begin apart); the ideal
    reality at the start itself; the draw is the trial seed's own stream."""
    import math

    from mowerlib.evaluate.protocols import paper90_trials
    from mowerlib.reality import load_reality, placed_start

    trials = paper90_trials(seed=0)
    default, ideal = load_reality("default"), load_reality("ideal")
    placed = np.array([placed_start(t, default) for t in trials])
    nominal = np.array([(t.start_x_m, t.start_y_m, math.radians(t.start_theta_deg))
                        for t in trials])  # fmt: skip
    off = placed - nominal
    assert np.abs(off[:, :2]).max() <= 0.01 and np.abs(off[:, 2]).max() <= math.radians(1.0)
    assert np.abs(off[:, :2]).max() > 0.008 and np.abs(off[:, 2]).max() > math.radians(0.8)
    assert len({tuple(p) for p in placed.round(9)}) == 90, "every trial its own placement"
    assert all(placed_start(t, ideal) == tuple(nominal[i]) for i, t in enumerate(trials))
    assert placed_start(trials[3], default) == placed_start(trials[3], default)


def test_the_kinematic_worlds_frames_can_be_lit_at_dusk():
    """`light` reaches the rendered camera: a dusk frame of the same scene is darker; a
    light the renderer does not know, or one given to MuJoCo, is refused."""
    from mowerlib.evaluate.setup import installed_camera, loop_sensor
    from mowerlib.evaluate.worlds import make_world
    from mowerlib.geometry import GeometryConfig
    from mowerlib.results import PROJECT_ROOT

    means = {}
    for light in ("daytime", "dusk"):
        weights = str(PROJECT_ROOT / "results" / "detector-field.pt")
        setup = make_world("kinematic", detector=weights, reality="default", light=light).setup
        installed, _, _ = installed_camera(setup, GeometryConfig(), 0)
        frames = [loop_sensor(setup, installed, seed).capture((0.0, 0.3, 0.0))
                  for seed in range(8)]  # fmt: skip
        means[light] = float(np.mean([f.mean() for f in frames]))
    assert means["dusk"] < 0.8 * means["daytime"], means
    with pytest.raises(ValueError, match="light must be one of"):
        make_world("kinematic", light="midnight")
    with pytest.raises(ValueError, match="world 'mujoco' takes no light"):
        make_world("mujoco", light="dusk")
