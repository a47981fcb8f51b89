"""The MuJoCo plant: motion from torque-limited wheel motors and tyre friction (issue 10's
physics acceptance), the model built from GeometryConfig, determinism byte for byte."""

import math
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, before MuJoCo loads
pytest.importorskip("mujoco")

from mowerlib.geometry import GeometryConfig  # noqa: E402
from mowerlib.world.mujoco import MujocoMower, MujocoWorldConfig, build_model  # noqa: E402
from mowerlib.world.mujoco.plant import REST_SPEED_M_S  # noqa: E402


@pytest.fixture(scope="module")
def flat():
    return build_model()


def test_model_mass_and_sizes_come_from_the_configs(flat):
    import mujoco

    total = mujoco.mj_getTotalmass(flat.model)
    assert 15.0 <= total <= 25.0, f"mower mass {total:.2f} kg, a robot mower's is 15–25 kg"
    assert flat.model.opt.timestep <= 0.002, f"physics step {flat.model.opt.timestep} s > 2 ms"
    g = GeometryConfig()
    mower = MujocoMower((0.0, 0.0, 0.0), flat)
    top = (
        mower.data.geom_xpos[flat.marker_geoms[0], 2]
        + flat.model.geom_size[flat.marker_geoms[0], 2]
    )
    assert top == pytest.approx(g.mower_top_height_m, abs=1e-3), (
        f"marker top at {top:.4f} m, GeometryConfig puts the top surface at {g.mower_top_height_m}"
    )
    for gid, fwd in zip(flat.marker_geoms, (g.marker1_forward_m, g.marker2_forward_m), strict=True):
        y = mower.data.geom_xpos[gid, 1]  # θ = 0: forward is +Y
        assert y == pytest.approx(fwd, abs=1e-3), f"marker at Y {y:.4f} m, configured {fwd} m"


def test_straight_at_0_1_m_s_for_5_s_moves_0_5_m(flat):
    mower = MujocoMower((0.0, 0.0, 0.0), flat)
    x0, y0, _ = mower.pose
    mower.run(0.1, 0.0, 5.0)
    x, y, th = mower.pose
    dist = math.hypot(x - x0, y - y0)
    assert dist == pytest.approx(0.5, rel=0.05), f"moved {dist:.4f} m, expected 0.5 m ± 5 %"
    assert abs(x - x0) < 0.01 and abs(th) < 0.01, f"drifted sideways {x - x0:.4f} m, θ {th:.4f}"


def test_turn_in_place_at_0_3_rad_s_for_5_s_turns_1_5_rad(flat):
    mower = MujocoMower((0.0, 0.0, 0.0), flat)
    mower.run(0.0, 0.3, 5.0)
    x, y, th = mower.pose
    assert th == pytest.approx(1.5, rel=0.10), f"turned {th:.4f} rad, expected 1.5 rad ± 10 %"
    assert math.hypot(x, y) < 0.02, f"the axle midpoint wandered {math.hypot(x, y):.4f} m"


@pytest.mark.parametrize("v", [0.1, 0.2])
def test_after_a_stop_the_mower_is_at_rest_within_2_cm(flat, v):
    mower = MujocoMower((0.0, 0.0, 0.0), flat)
    mower.run(v, 0.0, 2.0)
    at_stop = mower.pose
    mower.run(0.0, 0.0, 1.0)
    travel = math.dist(mower.pose[:2], at_stop[:2])
    assert travel < 0.02, f"travelled {travel:.4f} m after the stop from {v} m/s, limit 2 cm"
    speed, yaw_rate = mower.speeds
    assert speed < REST_SPEED_M_S and abs(yaw_rate) < REST_SPEED_M_S, (
        f"still moving {speed:.2e} m/s, {yaw_rate:.2e} rad/s one second after the stop"
    )


def test_plant_latency_and_stop_follow_simulated_mower(flat):
    """apply() executes the command sent one period earlier; stop() runs it out and rests."""
    mower = MujocoMower((0.0, 0.0, 0.0), flat)
    y0 = mower.pose[1]
    mower.apply(0.2, 0.0)  # executes the zero in flight
    assert abs(mower.pose[1] - y0) < 1e-3, f"moved {mower.pose[1] - y0:.4f} m during the latency"
    mower.apply(0.2, 0.0)
    moved = mower.pose[1] - y0
    assert moved == pytest.approx(0.04, rel=0.1), f"one 0.2 s period at 0.2 m/s moved {moved:.4f}"
    mower.stop()  # the 0.2 m/s still in flight runs, then rest
    assert mower.pose[1] - y0 == pytest.approx(0.08, abs=0.01)
    assert mower.speeds[0] < REST_SPEED_M_S
    assert len(mower.trajectory) == 5, (
        f"trajectory {len(mower.trajectory)}: start, 2 applies, 1 in flight, rest"
    )


def test_same_seed_same_trajectory_byte_for_byte():
    world = MujocoWorldConfig(bumps_amplitude_m=0.01, bumps_seed=3)
    runs = []
    for _ in range(2):
        mower = MujocoMower((0.1, -0.1, 0.3), build_model(world=world))
        for k in range(15):
            mower.apply(0.2, 0.6 * math.sin(k / 3))
        runs.append((np.array(mower.trajectory), mower.data.qpos.copy(), mower.data.qvel.copy()))
    for a, b in zip(runs[0], runs[1], strict=True):
        assert a.tobytes() == b.tobytes(), f"two runs differ by {np.abs(a - b).max():.3e}"


def test_bumpy_ground_heights_have_the_configured_amplitude_and_shake_the_mower():
    scene = build_model(world=MujocoWorldConfig(bumps_amplitude_m=0.01))
    peak = np.abs(scene.heights).max()
    assert peak == pytest.approx(0.01, rel=1e-6), f"bump peak {peak} m, configured 0.01 m"
    mower = MujocoMower((0.0, -0.2, 0.0), scene)
    zs = []
    for _ in range(25):
        mower.run(0.2, 0.0, 0.2)
        zs.append(float(mower.data.qpos[2]))
    assert np.ptp(zs) > 0.003, f"the axle's height varied {np.ptp(zs):.4f} m on 1 cm bumps"
    assert mower.pose[1] == pytest.approx(0.8, rel=0.1), (
        f"5 s at 0.2 m/s reached Y {mower.pose[1]:.3f}"
    )


def test_world_config_errors_name_the_value():
    with pytest.raises(ValueError, match="whole number"):
        MujocoWorldConfig(timestep_s=0.003)
    with pytest.raises(ValueError, match="bumps_amplitude_m"):
        MujocoWorldConfig(bumps_amplitude_m=-0.01)


def test_the_nominal_world_builds_the_same_model_text_as_before_the_variations():
    """Zero slope, lag and asymmetry add nothing to the MJCF (the committed records stand)."""
    from mowerlib.world.mujoco.model import mjcf_xml

    text = mjcf_xml(world=MujocoWorldConfig())
    assert "gravity=" not in text
    assert text.count(f'size="{MujocoWorldConfig().wheel_radius_m:.9g} ') == 2


def test_each_variation_changes_the_physics_it_names():
    """Unequal tyres turn a straight command; a motor lag slows the first period; a slope
    makes gravity pull along the lawn; a heavier chassis is heavier; the names are checked."""
    from mowerlib.world.mujoco.variations import VARIATIONS, variation_world

    def drive(name, v, omega, seconds):
        mower = MujocoMower((0.0, -0.5, 0.0), build_model(world=variation_world(name)))
        y0, th0 = mower.pose[1], mower.pose[2]
        mower.run(v, omega, seconds)
        return mower, mower.pose[1] - y0, mower.pose[2] - th0

    _, _, turn_nominal = drive("nominal", 0.1, 0.0, 2.0)
    _, _, turn_unequal = drive("wheel_asymmetry", 0.1, 0.0, 2.0)
    assert abs(turn_nominal) < math.radians(0.05) < math.radians(0.3) < abs(turn_unequal), (
        f"straight 2 s: nominal turned {math.degrees(turn_nominal):.3f}°, unequal tyres "
        f"{math.degrees(turn_unequal):.3f}°"
    )
    # the larger left tyre drives the left side faster: the mower turns right (θ falls)
    assert turn_unequal < 0
    _, dy_nominal, _ = drive("nominal", 0.1, 0.0, 0.2)
    lagging, dy_lag, _ = drive("motor_lag", 0.1, 0.0, 0.2)
    assert dy_lag < 0.7 * dy_nominal, f"first 0.2 s: {dy_lag:.4f} m lagged, {dy_nominal:.4f} m"
    assert lagging.setpoint.tolist() != lagging.target.tolist()
    slope = build_model(world=variation_world("slope"))
    gx, gy, gz = slope.model.opt.gravity
    assert gx == pytest.approx(9.81 * math.sin(math.radians(5.0))) and gy == pytest.approx(0)
    assert gz == pytest.approx(-9.81 * math.cos(math.radians(5.0)))
    import mujoco

    heavy = mujoco.mj_getTotalmass(build_model(world=variation_world("heavy")).model)
    nominal = mujoco.mj_getTotalmass(build_model().model)
    assert heavy - nominal == pytest.approx(25.5 - 17.0)
    assert set(VARIATIONS) == {"low_friction", "heavy", "slope", "bumps", "wheel_asymmetry",
                               "motor_lag"}  # fmt: skip
    with pytest.raises(ValueError, match="unknown MuJoCo variation 'icy'.*low_friction"):
        variation_world("icy")
    with pytest.raises(ValueError, match="slope_deg"):
        MujocoWorldConfig(slope_deg=50.0)
    with pytest.raises(ValueError, match="wheel_radius_asymmetry"):
        MujocoWorldConfig(wheel_radius_asymmetry=0.7)
    with pytest.raises(ValueError, match="motor_lag_s"):
        MujocoWorldConfig(motor_lag_s=-0.1)


def test_a_variation_is_an_option_of_the_mujoco_world_only():
    from mowerlib.evaluate.worlds import make_world

    assert make_world("mujoco", variation="motor_lag").setup.world.motor_lag_s == 0.15
    with pytest.raises(ValueError, match="world 'kinematic' takes no variation"):
        make_world("kinematic", variation="heavy")
    with pytest.raises(ValueError, match="bumps_m .* or a variation"):
        make_world("mujoco", variation="heavy", bumps_m=0.01)
