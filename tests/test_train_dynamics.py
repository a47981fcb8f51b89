"""Training with drive dynamics in the vector env (`dynamics`, `CurriculumConfig.train_dynamics`).

The default (no dynamics) must stay bit for bit what it was: a seeded rollout is compared with
the same rollout through the dynamics code path with the ideal `DynamicsConfig()`, and with
digests recorded on main before the option existed (b3f25f0).
"""

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from mowerlib.core.dynamics import (
    DYNAMICS_PRESETS,
    MUJOCO_IDENTIFIED,
    MUJOCO_NOMINAL,
    MUJOCO_RANGES,
    DynamicsConfig,
    DynamicsRanges,
    apply_dynamics,
    initial_state,
    load_dynamics_ranges,
    mujoco_ranges,
)
from mowerlib.core.kinematics import step_unicycle
from mowerlib.reality import REALITY_PRESETS, RealityConfig
from mowerlib.sim import MowerDockingVectorEnv

DEFAULT = REALITY_PRESETS["default"]
# sha256 of a 64-env, 200-step rollout (`_rollout`) on b3f25f0, before the dynamics option:
# exact bytes, and the values rounded to 1e-6 (the second survives a last-bit difference of
# another CPU's floating-point kernels; the first pins this platform, x86-64, numpy 2.4)
BEFORE = {
    "none": ("95e4c82e89ae8128282441577992ef9bc37768cf5285811211e8a46f200908ee",
             "d65b34f42c1b069987cef61f678fe35dae60ae19ad66571cfc223efeb9707991"),
    "default": ("6f5e472fb58ffe8ddc7abec3ad3849e3386bfe433d6d1840dd65e39dd9da2da2",
                "d069364a9d359dd7001e5e77bdda2ab9f52242ed09e184a9a4812d79010477aa"),
}  # fmt: skip


def _rollout(reality=None, **kwargs) -> list[np.ndarray]:
    """Every output of a seeded rollout with random actions (episodes end and autoreset)."""
    venv = MowerDockingVectorEnv(num_envs=64, reality=reality, **kwargs)
    rng = np.random.default_rng(11)
    obs, info = venv.reset(seed=5)
    parts = [obs, info["pose"]]
    for _ in range(200):
        obs, rew, term, trunc, info = venv.step(rng.integers(0, venv.single_action_space.n, 64))
        parts += [obs, rew, term, trunc, info["pose"], info["end_kind"]]
        if "final_obs" in info:
            parts += [info["final_obs"], info["_final_obs"], info["final_pose"],
                      info["episode_steps"]]  # fmt: skip
    return parts


def _digests(parts) -> tuple[str, str]:
    exact = b"".join(np.ascontiguousarray(p).tobytes() for p in parts)
    rounded = b"".join(np.round(np.asarray(p, dtype=float), 6).tobytes() for p in parts)
    return hashlib.sha256(exact).hexdigest(), hashlib.sha256(rounded).hexdigest()


@pytest.mark.parametrize("name", ["none", "default"])
def test_the_default_rollout_is_bit_for_bit_what_it_was_and_the_ideal_config_path_too(name):
    reality = DEFAULT if name == "default" else None
    default = _rollout(reality)
    _, rounded = _digests(default)
    assert rounded == BEFORE[name][1], "the default path changed (beyond 1e-6)"
    # the exact digest (BEFORE[name][0]) is this machine's: numpy's SIMD kernels for sin,
    # cos and exp differ in the last bits between CPUs (AVX2, AVX-512), so only the rounded
    # digest is asserted; bit for bit, the ideal config's path must equal the default's
    ideal = _rollout(reality, dynamics=DynamicsConfig())  # through apply_dynamics
    assert len(ideal) == len(default)
    for a, b in zip(default, ideal, strict=True):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_the_env_steps_the_body_speeds_of_apply_dynamics():
    start = (0.05, -0.1, 10.0)
    actions = np.array([20, 3, 7, 7, 0, 12])
    for reality in (None, RealityConfig(latency_steps=1, gain_error=0, velocity_noise=0,
                                        heading_rate_noise=0, deadband_m_s=0)):  # fmt: skip
        venv = MowerDockingVectorEnv(num_envs=1, reality=reality, dynamics=MUJOCO_NOMINAL)
        venv.reset(seed=0, options={"pose": start})
        table, dt = venv.config.action_array, venv.config.dt_s
        pose = (np.array([0.05]), np.array([-0.1]), np.radians([10.0]))
        state, sent = initial_state(1), np.zeros((1, 2))
        for a in actions:
            info = venv.step(np.array([a]))[4]
            v, w = (table[a] if reality is None else sent[0])[None].T  # latency: the last one
            sent = table[a][None]
            v_body, w_body, state = apply_dynamics(state, v, w, dt, MUJOCO_NOMINAL)
            pose = step_unicycle(*pose, v_body, w_body, dt)
            np.testing.assert_allclose(info["pose"][0], [p[0] for p in pose], rtol=0, atol=1e-12)


def test_ranges_are_drawn_per_mower_at_each_episode_start_from_the_env_seed():
    ranges = DynamicsRanges()

    def run(seed):
        venv = MowerDockingVectorEnv(num_envs=4, max_episode_steps=5, dynamics=ranges)
        venv.reset(seed=seed, options={"pose": (0.0, -0.1, 0.0)})
        poses, taus, speeds = [], [], []
        for _ in range(12):
            poses.append(venv.step(np.full(4, 20))[4]["pose"])
            taus.append(venv._dynamics.config.tau_w_s.copy())
            speeds.append(venv._dynamics.state.v.copy())
        return np.array(poses), np.array(taus), np.array(speeds)

    a, taus, speeds = run(3)
    b, taus_b, _ = run(3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(taus, taus_b)
    assert not np.array_equal(a, run(4)[0])
    venv = MowerDockingVectorEnv(num_envs=256, dynamics=ranges)
    venv.reset(seed=1)
    for f in dataclasses.fields(ranges):  # every field inside its range, mower by mower
        lo, hi = getattr(ranges, f.name)
        drawn = getattr(venv._dynamics.config, f.name)
        assert drawn.shape == (256,) and lo <= drawn.min() and drawn.max() <= hi, f.name
        assert drawn.std() > 0, f.name
    # the 5th step truncates: steps 1-4 share one draw, the restart draws anew, from rest
    assert (taus[0] == taus[3]).all() and (taus[4] != taus[3]).all()
    assert (speeds[4] == 0).all() and (speeds[3] > 0).all()
    # the draws are `DynamicsRanges.sample`'s from the env's generator
    venv = MowerDockingVectorEnv(num_envs=8, dynamics=ranges)
    venv.reset(seed=9, options={"pose": (0.0, -0.1, 0.0)})
    rng = np.random.default_rng(9)
    expected = ranges.sample(rng, 8)
    for f in dataclasses.fields(ranges):
        np.testing.assert_array_equal(getattr(venv._dynamics.config, f.name),
                                      getattr(expected, f.name))  # fmt: skip


def test_a_bad_dynamics_for_the_env_is_a_clear_error():
    with pytest.raises(ValueError, match="dynamics must be a DynamicsConfig, DynamicsRanges or "
                                         "None, got 'mujoco-ranges'"):  # fmt: skip
        MowerDockingVectorEnv(num_envs=2, dynamics="mujoco-ranges")
    with pytest.raises(ValueError, match=r"dynamics.tau_w_s must be a float or an array of "
                                         r"num_envs=2, got shape \(3,\)"):  # fmt: skip
        MowerDockingVectorEnv(num_envs=2, dynamics=DynamicsConfig(tau_w_s=np.zeros(3)))


def test_the_mujoco_ranges_are_the_identified_values_widened_by_two():
    record = json.loads(open("results/mujoco/sysid/summary.json").read())["summary"]
    fit, tau = record["turn_gain_fit"], record["time_constant_s"]
    identified = {
        "turn_deficit": sorted([fit["nominal"]["turn_deficit"], fit["loaded"]["turn_deficit"]]),
        "turn_deficit_per_rad_s": [fit["nominal"]["turn_deficit_per_rad_s"],
                                   fit["loaded"]["turn_deficit_per_rad_s"]],
        "tau_v_s": [tau["v_from_rest"], tau["v_stop"]],
        "tau_w_s": [tau["w_from_moving"], tau["w_from_rest"]],
        "accel_v_m_s2": [record["max_accel_m_s2"]] * 2,
        "accel_w_rad_s2": [record["max_yaw_accel_rad_s2"]] * 2,
    }  # fmt: skip
    for name, values in identified.items():
        np.testing.assert_allclose(MUJOCO_IDENTIFIED[name], values, rtol=3e-3, err_msg=name)
    asymmetry = record["asymmetry_gain_w_left_minus_right"].values()
    assert max(abs(a) for a in asymmetry) < 1e-9 and MUJOCO_RANGES.wheel_asymmetry == (0, 0)
    for name, (lo, hi) in MUJOCO_IDENTIFIED.items():
        if lo > 0:
            assert getattr(MUJOCO_RANGES, name) == pytest.approx((lo / 2, hi * 2)), name
        lo_r, hi_r = getattr(MUJOCO_RANGES, name)
        assert lo_r <= getattr(MUJOCO_NOMINAL, name) <= hi_r, name
    assert MUJOCO_RANGES.load_ratio == (1.0, 1.0)
    assert mujoco_ranges(1.0).tau_w_s == MUJOCO_IDENTIFIED["tau_w_s"]
    with pytest.raises(ValueError, match="factor must be a finite number ≥ 1, got 0.5"):
        mujoco_ranges(0.5)


def test_ranges_load_from_a_preset_a_mapping_or_a_file(tmp_path):
    assert load_dynamics_ranges("mujoco-ranges") is MUJOCO_RANGES
    assert load_dynamics_ranges("physics-ranges") == DynamicsRanges() == DYNAMICS_PRESETS[
        "physics-ranges"]  # fmt: skip
    plain = {k: list(v) for k, v in dataclasses.asdict(MUJOCO_RANGES).items()}
    assert load_dynamics_ranges(plain) == MUJOCO_RANGES
    path = tmp_path / "ranges.json"
    path.write_text(json.dumps({"tau_w_s": [0.0, 0.1]}))
    assert load_dynamics_ranges(path) == DynamicsRanges(tau_w_s=(0.0, 0.1))
    with pytest.raises(ValueError, match=r"one of \['mujoco-ranges', 'physics-ranges'\] or a "
                                         r"JSON file.*got 'mujoco'"):  # fmt: skip
        load_dynamics_ranges("mujoco")
    path.write_text(json.dumps({"tau": [0, 1]}))
    with pytest.raises(ValueError, match=r"unknown fields \['tau'\]; known: \['turn_deficit'"):
        load_dynamics_ranges(path)
    with pytest.raises(ValueError, match=r"tau_w_s must be \[low, high\], got 0.1"):
        load_dynamics_ranges({"tau_w_s": 0.1})


def test_the_curriculum_option_reaches_the_training_and_validation_envs():
    from mowerlib.agent import CurriculumConfig
    from mowerlib.agent.trainer import CurriculumTrainer
    from mowerlib.core import DockingConfig

    config = CurriculumConfig.for_run(2, num_envs=8, phase_max_env_steps=64,
                                      train_dynamics="mujoco-ranges")  # fmt: skip
    assert config.train_dynamics is MUJOCO_RANGES and config.dqn.seed == 2
    trainer = CurriculumTrainer(dataclasses.replace(config, validation_starts=16),
                                DockingConfig(), progress=False)  # fmt: skip
    assert trainer.venv.dynamics is MUJOCO_RANGES
    assert trainer.validation.venv.dynamics is MUJOCO_RANGES
    assert trainer.validation.reality_seed is not None  # the same draws in every validation
    plain = CurriculumTrainer(CurriculumConfig.for_run(2, num_envs=8), DockingConfig(),
                              progress=False)  # fmt: skip
    assert plain.venv.dynamics is None and plain.validation.reality_seed is None
    with pytest.raises(ValueError, match="train_dynamics must be DynamicsRanges or None .*got "
                                         "'mujoco-ranges'"):  # fmt: skip
        CurriculumConfig(train_dynamics="mujoco-ranges")


def test_an_agent_trained_with_dynamics_records_them_and_they_round_trip(tmp_path):
    from mowerlib.agent import CurriculumConfig, Policy
    from mowerlib.cli import main

    out = tmp_path / "agent.pt"
    assert main(["train", "--out", str(out), "--phase-env-steps", "64", "--num-envs", "8",
                 "--train-dynamics", "mujoco-ranges", "--quiet"]) == 0  # fmt: skip
    recorded = Policy.load(out).training_config
    assert recorded["train_dynamics"]["tau_w_s"] == list(MUJOCO_RANGES.tau_w_s)
    rebuilt = CurriculumConfig().with_settings({"train_dynamics": recorded["train_dynamics"]})
    assert rebuilt.train_dynamics == MUJOCO_RANGES
    # `--set` and a sweep's `set` take the preset name, or null
    assert (
        CurriculumConfig().with_settings({"train_dynamics": "physics-ranges"}).train_dynamics
        == DynamicsRanges()
    )
    assert CurriculumConfig.for_run(0, train_dynamics="mujoco-ranges").with_settings(
        {"train_dynamics": None}).train_dynamics is None  # fmt: skip
    # without the option the checkpoint's record has no key for it (as before the option)
    plain = tmp_path / "plain.pt"
    assert main(["train", "--out", str(plain), "--phase-env-steps", "64", "--num-envs", "8",
                 "--quiet"]) == 0  # fmt: skip
    assert "train_dynamics" not in Policy.load(plain).training_config
    assert "final_phase_patience" not in Policy.load(plain).training_config  # the same rule
    assert math.isclose(Policy.load(plain).training_config["dqn"]["tau"], 0.002)


def test_the_sweeps_agent_stage_passes_train_dynamics_through_set(monkeypatch, tmp_path):
    """A sweep point (or the stage's params) `set: {train_dynamics: mujoco-ranges}` reaches
    the curriculum through `with_settings`: `stage_agent` needs no change."""
    import mowerlib.agent
    from mowerlib.sweep import stages

    seen = []
    monkeypatch.setattr(mowerlib.agent, "train", lambda out, config, progress: seen.append(config))
    stages.stage_agent({"seed": 1, "set": {"train_dynamics": "mujoco-ranges"}}, {}, {}, tmp_path)
    stages.stage_agent({"seed": 1}, {"set": {"train_dynamics": "physics-ranges"}}, {}, tmp_path)
    assert seen[0].train_dynamics is MUJOCO_RANGES and seen[0].seed == 1
    assert seen[1].train_dynamics == DynamicsRanges()
