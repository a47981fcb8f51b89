"""A reality model for the simulated mower: what separates the hardware from the training sim.

Each part is switchable (0 turns it off) and seeded. `ideal` turns everything off; `default`
is the level the project's Table I is judged at; a JSON file gives any other level.

- `latency_steps` = 1 (0.2 s): camera exposure, detector, MQTT and the Pi relaying to the
  motor driver take about one 5 Hz period.
- `gain_error` = ±5 % per trial: wheel diameter, tyre pressure and motor calibration differ
  from nominal; drawn once per trial, separately for v and ω.
- `velocity_noise` = 5 % per step: torque ripple, uneven ground.
- `heading_rate_noise` = 5 % per step: wheel slip on grass turns the mower more or less than
  commanded.
- `deadband_m_s` = 0.02 m/s: motor drivers do not move below a small command (below the
  slowest action, so it only bites in sweeps).
- `camera_lateral_error_m` = ±3 mm and `camera_yaw_error_deg` = ±0.2°: the camera is mounted
  by hand; drawn once per evaluation run, so all trials share it.
- `image_noise_sigma` = 2 grey levels: sensor noise on top of the renderer's own.
- `placement_m` = ±1 cm and `placement_deg` = ±1°: the mower is put at each start by hand,
  so each repeat of a start begins a little elsewhere; drawn per trial (uniform), in every
  world (`placed_start`).
- `reading_noise_px` = 0 and `drop_probability` = 0: for the perfect-readings path only,
  Gaussian noise on the four readings (px) and a marker's reading lost in a frame.

The detector's own errors on rendered frames come from running it in the loop.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mowerlib.core.dynamics import DynamicsConfig, DynamicsState, apply_dynamics
from mowerlib.core.kinematics import COMMAND_LATENCY_STEPS, step_unicycle_one
from mowerlib.core.ops import SCALAR
from mowerlib.geometry import GeometryConfig

__all__ = ["RealityConfig", "REALITY_PRESETS", "load_reality", "SimulatedMower", "mounted_camera",
           "placed_start", "executed_velocity", "add_image_noise",
           "check_coast_at_line"]  # fmt: skip


@dataclass(frozen=True)
class RealityConfig:
    """Levels of each reality effect (see the module table for defaults and reasons)."""

    latency_steps: int = COMMAND_LATENCY_STEPS
    gain_error: float = 0.05
    velocity_noise: float = 0.05
    heading_rate_noise: float = 0.05
    deadband_m_s: float = 0.02
    camera_lateral_error_m: float = 0.003
    camera_yaw_error_deg: float = 0.2
    image_noise_sigma: float = 2.0
    reading_noise_px: float = 0.0
    drop_probability: float = 0.0
    placement_m: float = 0.01
    placement_deg: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.latency_steps, int) or self.latency_steps < 0:
            raise ValueError(f"latency_steps must be an integer ≥ 0, got {self.latency_steps!r}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise ValueError(f"reality {f.name} must be a finite number ≥ 0, got {value!r}")
        if self.drop_probability > 1:
            raise ValueError(f"drop_probability must be in [0, 1], got {self.drop_probability}")


REALITY_PRESETS = {
    "ideal": RealityConfig(
        latency_steps=0,
        gain_error=0.0,
        velocity_noise=0.0,
        heading_rate_noise=0.0,
        deadband_m_s=0.0,
        camera_lateral_error_m=0.0,
        camera_yaw_error_deg=0.0,
        image_noise_sigma=0.0,
        placement_m=0.0,
        placement_deg=0.0,
    ),  # fmt: skip
    "default": RealityConfig(),
}


def load_reality(spec: str | Path | RealityConfig) -> RealityConfig:
    """`ideal`, `default`, or a JSON file of RealityConfig fields (missing ones: default)."""
    if isinstance(spec, RealityConfig):
        return spec
    if str(spec) in REALITY_PRESETS:
        return REALITY_PRESETS[str(spec)]
    path = Path(spec)
    if not path.exists():
        raise ValueError(
            f"reality must be one of {sorted(REALITY_PRESETS)} or a JSON file, got {str(spec)!r}"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"reality file {path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"reality file {path} must hold a JSON object of fields")
    known = {f.name for f in dataclasses.fields(RealityConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"reality file {path}: unknown fields {unknown}; known: {sorted(known)}")
    return RealityConfig(**data)


def check_coast_at_line(reality: RealityConfig | None, dynamics, reality_name: str = "reality",
                        dynamics_name: str = "dynamics") -> None:  # fmt: skip
    """Refuse coasting at the line (the commands in flight executed after it: the vector env's
    `coast_at_line`, `CurriculumConfig.coast_at_line`) without a latency to coast on, or with
    drive dynamics (whose state the coast does not carry); the error names the caller's
    fields."""
    if reality is None or reality.latency_steps < 1 or dynamics is not None:
        latency = None if reality is None else reality.latency_steps
        raise ValueError(f"coast_at_line executes the commands in flight after the line: it "
                         f"needs {reality_name} with latency_steps ≥ 1 and no {dynamics_name}, "
                         f"got latency {latency} and {dynamics_name} {dynamics!r}")  # fmt: skip


def add_image_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """`image` (uint8) with Gaussian noise of σ `sigma` (pixel levels) from `rng`, clipped to
    8 bits: `np.clip(image + rng.normal(0, sigma, image.shape), 0, 255).astype(np.uint8)`,
    the same numbers, without its two frame-sized temporaries (most of the cost is the draw
    itself). The kinematic world's camera and MuJoCo's add `image_noise_sigma` this way."""
    noisy = rng.normal(0, sigma, image.shape)
    np.add(noisy, image, out=noisy)
    np.clip(noisy, 0, 255, out=noisy)
    return noisy.astype(np.uint8)


def mounted_camera(
    nominal: GeometryConfig, reality: RealityConfig, rng: np.random.Generator
) -> GeometryConfig:
    """The camera as installed: the nominal geometry off by a mounting error drawn once."""
    dx = rng.uniform(-1, 1) * reality.camera_lateral_error_m
    dyaw = rng.uniform(-1, 1) * reality.camera_yaw_error_deg
    return dataclasses.replace(
        nominal, camera_x_m=nominal.camera_x_m + dx, camera_yaw_deg=nominal.camera_yaw_deg + dyaw
    )


def placed_start(trial, reality: RealityConfig) -> tuple[float, float, float]:
    """Where the mower is put for `trial` (its start pose, X m, Y m, θ degrees, and seed):
    the start off by the hand's placement error, uniform within ±`placement_m` in X and Y
    and ±`placement_deg` in θ, from the trial's seed (a stream of its own: the trial's
    other draws are unchanged). Returns (X m, Y m, θ rad); with no placement error, the
    start itself."""
    x, y, theta = trial.start_x_m, trial.start_y_m, trial.start_theta_deg
    if reality.placement_m or reality.placement_deg:
        dx, dy, dth = np.random.default_rng([trial.seed, 53]).uniform(-1.0, 1.0, 3)
        x, y = x + dx * reality.placement_m, y + dy * reality.placement_m
        theta = theta + dth * reality.placement_deg
    return (float(x), float(y), math.radians(theta))


MAX_COAST_PERIODS = 25  # periods a mower with drive dynamics may coast after a stop (5 s)
REST_SPEED = 1e-6  # m/s and rad/s: below both, the drive is at rest


class SimulatedMower:
    """The plant: the unicycle with latency, gain error, noise, slip and a deadband.

    `apply(v, ω)` sends one command and advances one control period, executing the command
    sent `latency_steps` periods earlier (zero before the first). `stop()` sends zero and lets
    the commands still in flight run out, as a real mower does after a stop is sent.

    `limit`, when given, maps the velocity the mower would execute (after gain error, noise
    and deadband) to what its motors can do, e.g. `VelocityLimits.clamp_pair`: a limit on
    the command alone lets a large gain error drive the plant past it.

    `dynamics`, when given (a `DynamicsConfig` of floats), is the drive's response to what
    the motors execute (`mowerlib.core.dynamics`), from rest; `stop()` then also lets the
    mower coast until its speeds are below `REST_SPEED` (at most `MAX_COAST_PERIODS`), as
    the MuJoCo plant waits for rest. None (the default) or the ideal config: the unicycle.
    """

    def __init__(
        self, pose: tuple[float, float, float], reality: RealityConfig, dt: float,
        rng: np.random.Generator,
        limit: Callable[[float, float], tuple[float, float]] | None = None,
        dynamics: DynamicsConfig | None = None,
    ) -> None:  # fmt: skip
        self.pose = tuple(float(p) for p in pose)
        self.reality = reality
        self.dt = dt
        self.rng = rng
        self.gain_v = 1.0 + rng.uniform(-1, 1) * reality.gain_error
        self.gain_w = 1.0 + rng.uniform(-1, 1) * reality.gain_error
        self.in_flight: deque[tuple[float, float]] = deque([(0.0, 0.0)] * reality.latency_steps)
        self.trajectory = [self.pose]
        self.limit = limit
        if dynamics is not None and not isinstance(dynamics, DynamicsConfig):
            raise ValueError(f"dynamics must be a DynamicsConfig or None, got {dynamics!r}")
        self.dynamics = None if dynamics is None or dynamics.is_ideal else dynamics
        self.drive = DynamicsState(np.float64(0.0), np.float64(0.0))  # the body at rest

    def apply(self, v: float, omega: float) -> tuple[float, float, float]:
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"command must be finite, got v={v!r}, ω={omega!r}")
        self.in_flight.append((float(v), float(omega)))
        v_cmd, w_cmd = self.in_flight.popleft()
        z_v, z_w = self.rng.standard_normal(), self.rng.standard_normal()  # drawn every step
        v_act, w_act = executed_velocity(v_cmd, w_cmd, self.gain_v, self.gain_w, self.reality,
                                         z_v, z_w, SCALAR)  # fmt: skip
        if self.limit is not None:  # the motors' envelope bounds what is executed
            v_act, w_act = self.limit(v_act, w_act)
        if self.dynamics is not None:  # the body's response over the period
            v_act, w_act, self.drive = apply_dynamics(self.drive, v_act, w_act, self.dt,
                                                      self.dynamics)  # fmt: skip
            v_act, w_act = float(v_act), float(w_act)
        self.pose = step_unicycle_one(*self.pose, v_act, w_act, self.dt)
        self.trajectory.append(self.pose)
        return self.pose

    def stop(self) -> tuple[float, float, float]:
        """Zero command; the in-flight commands still run (latency), then the mower halts
        (with drive dynamics: coasts to rest)."""
        for _ in range(len(self.in_flight)):
            self.apply(0.0, 0.0)
        for _ in range(MAX_COAST_PERIODS if self.dynamics is not None else 0):
            if abs(self.drive.v) < REST_SPEED and abs(self.drive.w) < REST_SPEED:
                break
            self.apply(0.0, 0.0)  # the drive coasts to rest
        return self.pose


def executed_velocity(v_cmd, w_cmd, gain_v, gain_w, reality: RealityConfig, z_v, z_w, ops):
    """The actuation model: what the motors execute of the command (v_cmd m/s, w_cmd rad/s)
    that reaches them after the latency. Below `deadband_m_s` no motion, then the trial's
    gain errors, then the per-step relative noise with the standard normal draws z_v, z_w
    (None: that noise is off and was not drawn). Floats with `SCALAR` (`SimulatedMower`),
    arrays with `ARRAY` (`mowerlib.sim.actuation.VectorActuation`)."""
    if reality.deadband_m_s:
        v_cmd = ops.below_to_zero(v_cmd, reality.deadband_m_s)
    v_act, w_act = v_cmd * gain_v, w_cmd * gain_w
    if z_v is not None:
        v_act = v_act * (1 + reality.velocity_noise * z_v)
    if z_w is not None:
        w_act = w_act * (1 + reality.heading_rate_noise * z_w)
    return v_act, w_act
