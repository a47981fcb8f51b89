"""`mowerlib/MowerDockingMujoco-v0`: gymnasium's MuJoCo env conventions over the model."""

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, before MuJoCo loads
pytest.importorskip("mujoco")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import mowerlib.world.mujoco.env  # noqa: E402, F401  (registers the env)
from mowerlib.core import EndKind  # noqa: E402


def test_env_passes_gymnasiums_checker():
    env = gym.make("mowerlib/MowerDockingMujoco-v0").unwrapped
    check_env(env, skip_render_check=True)
    assert env.frame_skip == 100 and env.dt == pytest.approx(0.2), (env.frame_skip, env.dt)
    env.close()


def test_straight_drive_docks_from_a_given_pose_and_renders_the_station_camera():
    env = gym.make("mowerlib/MowerDockingMujoco-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0), "phase": 4})
    assert obs.shape == (12,) and np.allclose(info["pose"], 0.0, atol=2e-3), info["pose"]
    assert info["curriculum_phase"] == 4
    straight_fast = 2 * 7 + 3  # v = 0.2 m/s, ω = 0 in the speed-major default table
    assert tuple(env.unwrapped.config.actions[straight_fast]) == (0.2, 0.0)
    for steps in range(1, 60):  # noqa: B007  (steps is read after the loop)
        obs, reward, terminated, truncated, info = env.step(straight_fast)
        if terminated:
            break
    assert info["end_kind"] == EndKind.DOCKED, info
    # 1 m at 0.2 m/s is 25 periods, plus one of latency
    assert 25 <= steps <= 27, f"docked after {steps} steps"
    assert abs(info["pose"][0]) < 0.01 and abs(info["pose"][2]) < 0.02, info["pose"]
    assert set(info["reward_terms"]) >= {"dock", "v1_tracking", "u1_centering", "failure"}
    frame = env.render()
    assert frame.shape == (180, 320, 3) and frame.std() > 10
    env.close()


def test_segmentation_readings_match_the_geometry_on_flat_ground():
    geo = gym.make("mowerlib/MowerDockingMujoco-v0", observation_source="geometry")
    seg = gym.make("mowerlib/MowerDockingMujoco-v0", observation_source="segmentation")
    a, _ = geo.reset(options={"pose": (0.1, -0.1, 20.0)})
    b, _ = seg.reset(options={"pose": (0.1, -0.1, 20.0)})
    for action in (10, 10, 17, 3):
        a, *_ = geo.step(action)
        b, *_ = seg.step(action)
    px = np.abs(a - b) * np.array([160, 90, 160, 90] * 3)
    assert px.max() < 1.0, f"segmentation vs geometry readings differ by {px.max():.2f} px"
    geo.close()
    seg.close()


def test_bad_arguments_say_what_is_allowed():
    with pytest.raises(ValueError, match="observation_source"):
        gym.make("mowerlib/MowerDockingMujoco-v0", observation_source="image")
    env = gym.make("mowerlib/MowerDockingMujoco-v0")
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"speed": 1})
    env.close()
