"""The paper's stop rule in training: coasting past the line on the commands in flight
(`coast_at_line`) and a docking bonus only near the line (`dock_y_tolerance_m`)."""

import dataclasses

import numpy as np
import pytest

from mowerlib.agent import DQNConfig, Policy, train
from mowerlib.agent.checkpoint import CheckpointError, _docking_plain, docking_config_from_dict
from mowerlib.agent.curriculum_config import CurriculumConfig
from mowerlib.core import DockingConfig, action_grid
from mowerlib.core.config import DEFAULT_TURN_RATES_RAD_S
from mowerlib.core.reward import dock_v_tolerance, reward_terms
from mowerlib.core.task import EndKind
from mowerlib.geometry import Geometry
from mowerlib.reality import REALITY_PRESETS, RealityConfig
from mowerlib.sim import MowerDockingVectorEnv

LATENCY_ONLY = RealityConfig(latency_steps=1, gain_error=0, velocity_noise=0,
                             heading_rate_noise=0, deadband_m_s=0)  # fmt: skip
STRAIGHT_0_1 = 10  # (0.1 m/s, 0 rad/s) in the default action table


def tiny(**overrides) -> CurriculumConfig:
    dqn = DQNConfig(batch_size=32, buffer_size=5_000, learning_starts=200,
                    epsilon_decay_steps=2_000, seed=1)  # fmt: skip
    base = dict(num_envs=16, phase_thresholds=(1e9,) * 4, phase_max_env_steps=(800,) * 4,
                return_window=10, validation_starts=16, validation_every=20, dqn=dqn)  # fmt: skip
    base.update(overrides)
    return CurriculumConfig(**base)


def _drive_to_the_line(coast: bool) -> tuple[float, float, dict]:
    docking = DockingConfig()
    assert tuple(docking.action_array[STRAIGHT_0_1]) == (0.1, 0.0)
    target_y = float(Geometry(docking.geometry).target_pose[1])
    venv = MowerDockingVectorEnv(num_envs=1, reality=LATENCY_ONLY, coast_at_line=coast)
    venv.reset(seed=0, options={"pose": (0.0, target_y - 0.015, 0.0)})
    _, _, terminated, _, _ = venv.step(np.array([STRAIGHT_0_1]))  # executes the zero in flight
    assert not terminated[0]
    _, reward, terminated, _, info = venv.step(np.array([STRAIGHT_0_1]))  # 2 cm: past the line
    assert terminated[0] and info["end_kind"][0] == EndKind.DOCKED
    return float(info["final_pose"][0, 1]) - target_y, float(reward[0]), info


def test_coasting_executes_the_command_in_flight_after_the_line():
    at_crossing, _, _ = _drive_to_the_line(coast=False)
    at_rest, _, info = _drive_to_the_line(coast=True)
    assert at_crossing == pytest.approx(0.005, abs=1e-9)  # 1.5 cm short, then 2 cm
    assert at_rest == pytest.approx(0.025, abs=1e-9)  # and the command in flight: 2 cm more
    geometry = Geometry(DockingConfig().geometry)  # the final reading is the rest pose's
    np.testing.assert_allclose(info["readings"][0], geometry.marker_centers(info["pose"][0])[0],
                               atol=1e-6)  # fmt: skip


def test_coasting_needs_a_latency_and_no_dynamics():
    with pytest.raises(ValueError, match="latency_steps ≥ 1"):
        MowerDockingVectorEnv(num_envs=1, coast_at_line=True)
    with pytest.raises(ValueError, match="and no train_dynamics, got latency None"):
        CurriculumConfig(coast_at_line=True)
    with pytest.raises(ValueError, match="got latency 0"):
        no_latency = dataclasses.replace(LATENCY_ONLY, latency_steps=0)
        CurriculumConfig(coast_at_line=True, train_reality=no_latency)
    with pytest.raises(ValueError, match="dock_y_tolerance_m must be a distance > 0 m .*got 0"):
        CurriculumConfig(dock_y_tolerance_m=0)


def test_the_bonus_needs_a_stop_within_the_y_tolerance():
    docking = DockingConfig()
    geometry = Geometry(docking.geometry)
    tolerance = dock_v_tolerance(geometry, 0.01)
    assert all(t > 0 for t in tolerance)
    plain = docking.reward
    near = dataclasses.replace(plain, dock_v_tolerance=tolerance)
    phase = plain.phase(4)

    def reward(config, dy):
        reading = geometry.marker_centers(geometry.target_pose + [0.0, dy, 0.0])[0]
        docked = np.array([EndKind.DOCKED])
        r, terms = reward_terms(tuple(np.array([c]) for c in reading), docked, phase,
                                geometry.target_v, config)  # fmt: skip
        return float(r[0]), float(terms["dock"][0])

    assert reward(plain, 0.005) == reward(plain, 0.03) == (phase.dock_reward, phase.dock_reward)
    assert reward(near, 0.005) == (phase.dock_reward, phase.dock_reward)  # within 1 cm
    assert reward(near, 0.03) == (0.0, 0.0)  # 3 cm past: no bonus, no penalty (the 2·c1 band)


def test_a_checkpoint_carries_the_options_and_stays_as_before_without_them(tmp_path):
    plain = _docking_plain(DockingConfig())
    assert "dock_v_tolerance" not in plain["reward"]  # the bytes of a checkpoint before them
    assert docking_config_from_dict(plain) == DockingConfig()
    with_tolerance = dataclasses.replace(DockingConfig().reward, dock_v_tolerance=(0.01, 0.02))
    docking = dataclasses.replace(DockingConfig(), reward=with_tolerance)
    assert docking_config_from_dict(_docking_plain(docking)) == docking  # a tuple again

    cfg = tiny(train_reality=REALITY_PRESETS["default"], observation_commands=1,
               coast_at_line=True, dock_y_tolerance_m=0.02, max_episode_steps=60)  # fmt: skip
    out = train(tmp_path / "agent.pt", cfg, progress=False, figure="")
    policy = Policy.load(out.checkpoint)
    assert policy.training_config["coast_at_line"] is True
    assert policy.training_config["dock_y_tolerance_m"] == 0.02
    expected = dock_v_tolerance(Geometry(policy.docking_config.geometry), 0.02)
    assert policy.docking_config.reward.dock_v_tolerance == pytest.approx(expected)
    plain_run = train(tmp_path / "plain.pt", tiny(), progress=False, figure="")
    default = Policy.load(plain_run.checkpoint)
    assert "coast_at_line" not in default.training_config
    assert "dock_y_tolerance_m" not in default.training_config
    assert default.docking_config.reward.dock_v_tolerance is None


def test_a_slower_slowest_speed_trains_an_agent_with_that_table(tmp_path):
    speeds = (0.03, 0.05, 0.1, 0.2)
    cfg = tiny(train_reality=REALITY_PRESETS["default"], observation_commands=1,
               coast_at_line=True, speeds_m_s=speeds, max_episode_steps=60)  # fmt: skip
    policy = Policy.load(train(tmp_path / "slow.pt", cfg, progress=False, figure="").checkpoint)
    assert policy.docking_config.actions == action_grid(speeds, DEFAULT_TURN_RATES_RAD_S)
    assert policy.n_actions == 28 and tuple(policy.training_config["speeds_m_s"]) == speeds
    assert policy.network.n_actions == 28  # the network's head is the new table's
    with pytest.raises(CheckpointError, match="28 actions"):  # an env of another table refuses
        Policy.load(tmp_path / "slow.pt", docking_config=DockingConfig())
    default = Policy.load(train(tmp_path / "plain.pt", tiny(), progress=False,
                                figure="").checkpoint)  # fmt: skip
    assert "speeds_m_s" not in default.training_config and default.n_actions == 21


@pytest.mark.parametrize("speeds, message", [
    ((0.1, 0.05), "must be in increasing order"), ((0.0, 0.1), r"> 0 m/s, got \[0\.0\]"),
    ((), "an empty table"), ((0.05, 0.05, 0.1), "each speed once"),
    ((True, 0.1), r"got \[True\]"), ((0.05, float("inf")), r"got \[inf\]"),
])  # fmt: skip
def test_speeds_must_be_increasing_forward_speeds(speeds, message):
    with pytest.raises(ValueError, match=message):
        CurriculumConfig(speeds_m_s=speeds)


def test_the_slowest_speed_must_move_the_mower_through_the_deadband():
    deadband = REALITY_PRESETS["default"].deadband_m_s
    with pytest.raises(ValueError, match=rf"slowest, 0.019 m/s.*deadband of {deadband} m/s"):
        CurriculumConfig(train_reality=REALITY_PRESETS["default"], speeds_m_s=(0.019, 0.1))
    CurriculumConfig(train_reality=REALITY_PRESETS["default"], speeds_m_s=(deadband, 0.1))
