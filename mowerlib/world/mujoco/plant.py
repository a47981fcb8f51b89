"""The plant: a MuJoCo mower that takes (v, ω) commands at 5 Hz.

A command becomes the two wheels' speed targets through the track width, ω_left = (v −
ω·b/2)/r and ω_right = (v + ω·b/2)/r. Each wheel's motor driver runs a PI speed loop on its
encoder at the physics rate and applies a torque within the motor's limit (anti-windup: the
integral holds while the torque is saturated; with `MujocoWorldConfig.motor_lag_s` the
loop's set-point follows the target through a first-order lag; with `wheel_radius_asymmetry`
the tyres differ from the `r` assumed here); the tyres' friction on the ground, the body's
mass and inertia and the skid decide what the mower does (acceleration, slip and drift come
from the physics; there is no hand-set noise). The loop is computed here rather than as
MuJoCo velocity actuators because an implicit integrator's actuator damping ignores the
torque limit (the wheels then spin up as if far heavier) and an explicit velocity actuator
stiff enough to track has no integral action (8 % speed lag in a turn). It stands where
`mowerlib.reality.SimulatedMower` does in `run_closed_loop(loop, plant, sensor)`: `pose`,
`trajectory`, `apply(v, ω)`, `stop()`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mowerlib.world.mujoco.model import MowerModel, build_model, import_mujoco

__all__ = ["MujocoMower", "REST_SPEED_M_S"]

REST_SPEED_M_S = 1e-3  # below this (and 1 mrad/s) the mower counts as at rest
MAX_REST_S = 2.0  # s of physics `stop` waits at most for the mower to come to rest


def _yaw_quat(theta: float) -> np.ndarray:
    """Body quaternion (w, x, y, z) of heading θ (from +Y): the body's x axis points along
    (−sin θ, cos θ), a yaw of θ + 90° about +Z."""
    half = (theta + math.pi / 2) / 2
    return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])


class MujocoMower:
    """One mower in a compiled scene (`MowerModel`), placed at a start pose and settled.

    `apply(v, ω)` sends one command and runs one control period of physics (the command sent
    `command_latency_steps` periods earlier is the one executed, zero before the first);
    `stop()` sends zero, runs the commands in flight out, and waits until the mower is at
    rest. `pose` is the rear-axle midpoint's (X, Y) and the heading θ (from +Y).
    """

    def __init__(
        self, start_pose, mower_model: MowerModel | None = None, settle: bool = True
    ) -> None:
        self.mujoco = import_mujoco()
        self.scene = mower_model or build_model()
        self.model = self.scene.model
        self.data = self.mujoco.MjData(self.model)
        w = self.scene.world
        self.half_track = w.track_width_m / 2
        self.wheel_radius = w.wheel_radius_m
        self.substeps = w.substeps
        self.dt = w.control_period_s
        self.in_flight: deque[tuple[float, float]] = deque([(0.0, 0.0)] * w.command_latency_steps)
        self.kp, self.ki, self.torque = (
            w.wheel_speed_gain,
            w.wheel_speed_integral_gain,
            w.wheel_torque_nm,
        )
        joint = self.mujoco.mjtObj.mjOBJ_JOINT
        names = ("left_wheel", "right_wheel")
        ids = [self.mujoco.mj_name2id(self.model, joint, n) for n in names]
        self.wheel_dofs = np.array([self.model.jnt_dofadr[i] for i in ids])
        # a motor lag: each wheel's set-point follows its target through a first-order lag
        lag = w.motor_lag_s
        self.lag_gain = 1.0 - math.exp(-float(self.model.opt.timestep) / lag) if lag else None
        self.target = np.zeros(2)
        self.integral = np.zeros(2)
        self.setpoint = np.zeros(2)
        self.place(start_pose, settle)
        self.trajectory = [self.pose]

    # ------------------------------------------------------------------ state
    def place(self, pose, settle: bool = True) -> None:
        """Put the mower at (X m, Y m, θ rad) just above the ground and let it settle (or,
        without `settle`, with its wheels exactly on flat ground: a pose to render)."""
        x, y, theta = (float(p) for p in pose)
        mj = self.mujoco
        mj.mj_resetData(self.model, self.data)
        ground = max(self.scene.ground_height(px, py) for px, py in self._footprint(x, y, theta))
        q = self.scene.free_qpos
        lift = 0.003 if settle else 0.0
        tyre = max(self.scene.world.wheel_radii_m)  # the larger tyre, when unequal
        self.data.qpos[q : q + 3] = (x, y, ground + tyre + lift)
        self.data.qpos[q + 3 : q + 7] = _yaw_quat(theta)
        self.data.ctrl[:] = 0.0
        self.target = np.zeros(2)
        self.integral = np.zeros(2)
        self.setpoint = np.zeros(2)
        mj.mj_forward(self.model, self.data)
        if settle:
            self._physics(round(self.scene.world.settle_s / self.model.opt.timestep))
        self.data.time = 0.0

    def _footprint(self, x: float, y: float, theta: float):
        s, c = math.sin(theta), math.cos(theta)
        fwd = self.scene.world.skid_forward_m
        for f, left in ((0.0, self.half_track), (0.0, -self.half_track), (fwd, 0.0)):
            yield x - s * f - c * left, y + c * f - s * left

    @property
    def pose(self) -> tuple[float, float, float]:
        b = self.scene.mower_body
        x, y = float(self.data.xpos[b, 0]), float(self.data.xpos[b, 1])
        fwd = self.data.xmat[b].reshape(3, 3)[:, 0]  # body x axis in the world
        return (x, y, math.atan2(-float(fwd[0]), float(fwd[1])))

    @property
    def body(self) -> list[float]:
        """The generalized positions (qpos): what a frame of this mower depends on (the
        mower node reports them over MQTT, `mowerlib.world.mujoco.remote`)."""
        return self.data.qpos.tolist()

    @property
    def speeds(self) -> tuple[float, float]:
        """Planar speed (m/s) of the body origin and yaw rate (rad/s), from the free joint."""
        v = self.scene.free_qvel
        lin = self.data.qvel[v : v + 3]
        return float(math.hypot(lin[0], lin[1])), float(self.data.qvel[v + 5])

    # ------------------------------------------------------------------ commands
    def wheel_targets(self, v: float, omega: float) -> tuple[float, float]:
        """(left, right) wheel speed targets (rad/s) for a body command (v m/s, ω rad/s)."""
        return ((v - omega * self.half_track) / self.wheel_radius,
                (v + omega * self.half_track) / self.wheel_radius)  # fmt: skip

    def run(self, v: float, omega: float, seconds: float) -> None:
        """Hold one command for `seconds` of physics (no latency; for tests and the env)."""
        self.target = np.array(self.wheel_targets(v, omega))
        self._physics(round(seconds / self.model.opt.timestep))

    def _physics(self, steps: int) -> None:
        """`steps` physics steps, the motor drivers' PI speed loops updated at each (on
        Python floats: numpy's per-call overhead on two numbers is most of a step's cost)."""
        model, data, step = self.model, self.data, self.mujoco.mj_step
        dt, kp, ki, limit = float(model.opt.timestep), self.kp, self.ki, self.torque
        qvel, ctrl = data.qvel, data.ctrl
        (dof_l, dof_r), (target_l, target_r) = self.wheel_dofs.tolist(), self.target.tolist()
        integral_l, integral_r = self.integral.tolist()
        lag, (set_l, set_r) = self.lag_gain, self.setpoint.tolist()
        for _ in range(steps):
            if lag is None:  # no motor lag: the set-point is the target
                error_l, error_r = target_l - qvel[dof_l], target_r - qvel[dof_r]  # rad/s
            else:
                set_l += (target_l - set_l) * lag
                set_r += (target_r - set_r) * lag
                error_l, error_r = set_l - qvel[dof_l], set_r - qvel[dof_r]
            torque_l = kp * error_l + ki * integral_l
            torque_r = kp * error_r + ki * integral_r
            if -limit < torque_l < limit:  # anti-windup: integrate only when unsaturated
                integral_l += error_l * dt
            else:
                torque_l = limit if torque_l > 0 else -limit
            if -limit < torque_r < limit:
                integral_r += error_r * dt
            else:
                torque_r = limit if torque_r > 0 else -limit
            ctrl[0], ctrl[1] = torque_l, torque_r
            step(model, data)
        self.integral = np.array([integral_l, integral_r], dtype=float)
        self.setpoint = np.array([set_l, set_r], dtype=float)
        self.mujoco.mj_forward(model, data)

    def apply(self, v: float, omega: float) -> tuple[float, float, float]:
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"command must be finite, got v={v!r}, ω={omega!r}")
        self.in_flight.append((float(v), float(omega)))
        self.run(*self.in_flight.popleft(), self.dt)
        self.trajectory.append(self.pose)
        return self.pose

    def stop(self) -> tuple[float, float, float]:
        """Zero command; the in-flight commands still run, then the mower comes to rest."""
        for _ in range(len(self.in_flight)):
            self.apply(0.0, 0.0)
        for _ in range(round(MAX_REST_S / self.dt)):
            v, w = self.speeds
            if v < REST_SPEED_M_S and abs(w) < REST_SPEED_M_S:
                break
            self.run(0.0, 0.0, self.dt)
        self.trajectory.append(self.pose)
        return self.pose
