import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mowerlib.core.reward import RewardConfig
from mowerlib.geometry import Geometry
from mowerlib.sim import ENV_ID, DockingConfig, EndKind, MowerDockingEnv, rollout

STRAIGHT_SLOW = 3  # (0.05 m/s, 0 rad/s) in the default table
STRAIGHT_MID = 10  # (0.1 m/s, 0 rad/s)


def test_check_env_passes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, render_mode="rgb_array")
        check_env(env.unwrapped)
        check_env(gym.make(ENV_ID, observation_source="image").unwrapped, skip_render_check=True)


def test_registered_env_has_time_limit_and_spaces():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 300
    assert env.action_space.n == 21
    assert env.observation_space.shape == (12,) and env.observation_space.dtype == np.float32
    assert np.isfinite(env.observation_space.low).all()
    assert np.isfinite(env.observation_space.high).all()


def test_default_action_table_is_the_design_grid():
    env = MowerDockingEnv()
    assert env.config.actions[STRAIGHT_SLOW] == (0.05, 0.0)
    assert env.config.actions[STRAIGHT_MID] == (0.1, 0.0)
    assert {v for v, _ in env.config.actions} == {0.05, 0.1, 0.2}


def test_seeded_resets_reproduce_exactly():
    def rollout(seed):
        env = gym.make(ENV_ID)
        obs, info = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(seed)
        for _ in range(40):
            obs, r, term, trunc, info = env.step(int(rng.integers(21)))
            out.append(np.append(obs, r))
            if term or trunc:
                obs, _ = env.reset()
                out.append(obs)
        return np.concatenate(out)

    np.testing.assert_array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7), rollout(8))


def test_reset_fills_history_with_first_reading_and_samples_paper_distribution():
    env = MowerDockingEnv()
    poses = []
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[:4], obs[4:8])
        np.testing.assert_array_equal(obs[4:8], obs[8:])
        np.testing.assert_allclose(obs[8:], info["readings"], atol=1e-7)
        poses.append(info["pose"])
    poses = np.array(poses)
    assert poses[:, :2].min() >= -0.2 and poses[:, :2].max() <= 0.2
    assert np.degrees(np.abs(poses[:, 2])).max() <= 30
    assert np.degrees(poses[:, 2]).std() > 12  # spread over the range, not a constant


def test_exact_start_pose_and_history_shifts_oldest_first():
    env = MowerDockingEnv()
    obs0, info = env.reset(options={"pose": (0.1, -0.1, 15.0)})
    assert info["pose"] == pytest.approx((0.1, -0.1, math.radians(15)))
    obs1, *_ = env.step(STRAIGHT_MID)
    obs2, *_, info2 = env.step(STRAIGHT_MID)
    np.testing.assert_array_equal(obs2[:4], obs0[8:])
    np.testing.assert_array_equal(obs2[4:8], obs1[8:])
    np.testing.assert_allclose(obs2[8:], info2["readings"], atol=1e-7)
    geometry = Geometry()
    np.testing.assert_allclose(
        obs2[8:], geometry.marker_centers(np.array(info2["pose"]))[0], atol=1e-6
    )


def test_docking_at_target_in_phase_2_gives_150_and_terminates():
    env = MowerDockingEnv(curriculum_phase=2)
    env.reset(options={"pose": (0.0, 0.995, 0.0)})
    _, reward, terminated, truncated, info = env.step(STRAIGHT_SLOW)
    assert info["pose"][1] >= 1.0
    assert terminated and not truncated and info["end_kind"] == EndKind.DOCKED
    assert reward == 150.0 and info["reward_terms"]["dock"] == 150.0


def test_final_step_between_c1_and_2c1_gives_zero():
    env = MowerDockingEnv(curriculum_phase=2)
    geometry = env.geometry
    lo, hi = 0.0, 0.2  # bisect X so that the final max |u| is 0.075 (between c1 and 2·c1)
    for _ in range(60):
        mid = (lo + hi) / 2
        u = geometry.marker_centers(np.array([mid, 1.0, 0.0]))[0][[0, 2]]
        lo, hi = (mid, hi) if np.abs(u).max() < 0.075 else (lo, mid)
    env.reset(options={"pose": (lo, 0.995, 0.0)})
    _, reward, terminated, _, info = env.step(STRAIGHT_SLOW)
    worst = max(abs(info["readings"][0]), abs(info["readings"][2]))
    assert 0.05 <= worst < 0.1 and terminated
    assert reward == 0.0


def test_mid_episode_reward_is_the_paper_penalty_of_the_reading():
    env = MowerDockingEnv(curriculum_phase=4)
    env.reset(options={"pose": (0.1, 0.0, -10.0)})
    _, reward, terminated, _, info = env.step(STRAIGHT_MID)
    u1, v1, u2, v2 = info["readings"]
    v10, v20 = env.geometry.target_readings[1], env.geometry.target_readings[3]
    hand = -(10 * abs(v1 - v10) + 10 * abs(v2 - v20) + 10 * abs(u1) + 10 * abs(u2))
    assert not terminated and reward == pytest.approx(hand, abs=1e-9)
    assert sum(info["reward_terms"].values()) == pytest.approx(reward, abs=1e-12)


def test_marker_leaving_image_is_a_failure():
    env = MowerDockingEnv()
    env.reset(options={"pose": (0.0, 0.0, 60.0)})
    for _ in range(100):
        obs, reward, terminated, _, info = env.step(20)  # fast, turning further left
        if terminated:
            break
    assert terminated and info["end_kind"] == EndKind.FAILED
    assert info["failure"] in ("marker_out_of_view", "turned_away")
    assert info["reward_terms"]["failure"] == -RewardConfig().failure_penalty
    assert env.observation_space.contains(obs)  # readings clipped into the Box


def test_time_limit_truncates():
    env = gym.make(ENV_ID, max_episode_steps=5)
    env.reset(options={"pose": (0.0, -0.2, 0.0)})
    for _ in range(5):
        _, _, terminated, truncated, _ = env.step(STRAIGHT_SLOW)
    assert truncated and not terminated


def test_phase_changes_between_episodes():
    env = MowerDockingEnv(curriculum_phase=1)
    env.reset(options={"phase": 3, "pose": (0.0, 0.0, 0.0)})
    assert env.curriculum_phase == 3
    _, _, _, _, info = env.step(STRAIGHT_MID)
    assert info["curriculum_phase"] == 3
    env.curriculum_phase = 4
    assert env.curriculum_phase == 4


def test_render_returns_camera_image_with_red_and_black_markers():
    env = MowerDockingEnv(render_mode="rgb_array")
    env.reset(options={"pose": (0.0, 0.0, 0.0)})
    image = env.render()
    assert image.shape == (180, 320, 3) and image.dtype == np.uint8
    red = (image[..., 0] > 150) & (image[..., 1] < 80)
    black = image.max(axis=2) < 60
    assert red.sum() >= 4 and black.sum() >= 4
    assert (image == 255).all(axis=2).mean() > 0.95  # white background


def test_image_source_reads_close_to_geometry():
    geo = MowerDockingEnv()
    img = MowerDockingEnv(observation_source="image")
    for pose in [(0.0, 0.0, 0.0), (0.15, -0.1, 20.0), (-0.03, 0.9, -5.0)]:
        o1, _ = geo.reset(options={"pose": pose})
        o2, _ = img.reset(options={"pose": pose})
        pixel_u, pixel_v = 2 / 320, 2 / 180
        assert np.abs(o1[0::2] - o2[0::2]).max() < 1.5 * pixel_u
        assert np.abs(o1[1::2] - o2[1::2]).max() < 1.5 * pixel_v


def test_image_source_holds_last_reading_when_reader_misses():
    calls = {"n": 0}

    def flaky_reader(image):
        calls["n"] += 1
        return [np.nan] * 4 if calls["n"] > 1 else [0.01, -0.4, 0.02, -0.5]

    env = MowerDockingEnv(observation_source="image", marker_reader=flaky_reader)
    env.reset(options={"pose": (0.0, 0.0, 0.0)})
    obs, _, _, _, info = env.step(STRAIGHT_MID)
    np.testing.assert_allclose(obs[8:], [0.01, -0.4, 0.02, -0.5], atol=1e-7)
    assert info["missed_readings"] == 2


@pytest.mark.parametrize("bad", [21, -1, 2.0, "3", None, np.array([1, 2]), True])
def test_action_outside_action_space_is_a_clear_error(bad):
    env = MowerDockingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an integer index in 0..20, got"):
        env.step(bad)


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        ((float("nan"), 0.0, 0.0), "must be finite"),
        ((0.0, 0.0, float("inf")), "must be finite"),
        ((2.0, 0.0, 0.0), r"\(2.0, 0.0, 0.0\).*outside the workspace"),
        ((0.0, 1.2, 0.0), "outside the workspace"),
        ((0.0, 0.0, 120.0), "outside the workspace"),
        ((0.9, 0.0, 0.0), "outside the camera image"),
        ((0.0, 0.0), "must be"),
    ],
)
def test_bad_start_pose_is_a_clear_error(pose, match):
    with pytest.raises(ValueError, match=match):
        MowerDockingEnv().reset(options={"pose": pose})


def test_bad_constructor_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="observation_source must be one of .*got 'pixels'"):
        MowerDockingEnv(observation_source="pixels")
    with pytest.raises(ValueError, match="curriculum_phase must be an integer in 1..4, got 7"):
        MowerDockingEnv(curriculum_phase=7)
    with pytest.raises(ValueError, match="curriculum_phase"):
        MowerDockingEnv().reset(options={"phase": 0})
    with pytest.raises(ValueError, match="unknown reset options"):
        MowerDockingEnv().reset(options={"start": 1})
    with pytest.raises(ValueError, match="render_mode"):
        MowerDockingEnv(render_mode="human")
    with pytest.raises(ValueError, match="actions must be"):
        DockingConfig(actions=((0.1,),))


def test_straight_approach_from_axis_docks_centered():
    env = MowerDockingEnv(curriculum_phase=4)
    env.reset(options={"pose": (0.0, 0.0, 0.0)})
    total, steps = 0.0, 0
    while True:
        _, r, terminated, _, info = env.step(STRAIGHT_SLOW)
        total += r
        steps += 1
        if terminated:
            break
    assert info["end_kind"] == EndKind.DOCKED and steps == 100  # 1 m at 1 cm per step
    assert r == 150.0


def test_rollout_of_a_slow_straight_drive_docks_with_the_phase_bonus():
    env = MowerDockingEnv()
    slow = env.config.actions.index((0.05, 0.0))
    drive = rollout(env, slow, pose=(0.0, 0.0, 0.0), phase=2)
    assert drive.docked and drive.steps == 100  # 1 m at 1 cm per step
    assert drive.rewards[-1] == 150.0 and drive.terms[-1]["dock"] == 150.0
    assert drive.total == pytest.approx(sum(drive.rewards)) and len(drive.trajectory) == 101
    short = rollout(env, lambda obs: slow, pose=(0.1, 0.0, 0.0), phase=1, max_steps=7)
    assert short.steps == 7 and not short.docked
    assert short.trajectory[-1][1] == pytest.approx(0.07)
