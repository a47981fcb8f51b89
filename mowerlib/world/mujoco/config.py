"""The MuJoCo world's settings: the mower's physical build, the ground, the scene's look.

Lengths of the camera, the body and the markers come from `GeometryConfig` (one source of
truth); what only a physics engine needs (masses, wheels, motors, friction, time step) is
here. None of these values was chosen by looking at MuJoCo docking trials: they are a
plausible 20 kg robot mower's (a Husqvarna/Worx-sized machine) and MuJoCo's usual settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mowerlib.core import COMMAND_LATENCY_STEPS, CONTROL_PERIOD_S

__all__ = ["MujocoWorldConfig", "SceneConfig", "GROUND_TEXTURES", "check_control_period"]

GROUND_TEXTURES = ("grass", "gravel", "brick", "noise", "checker")
"""Ground looks: three photographs shipped with scikit-image, two procedural textures."""


@dataclass(frozen=True)
class MujocoWorldConfig:
    """The mower's build and the ground it drives on."""

    # mass and body
    chassis_mass_kg: float = 17.0  # kg, body with battery and blade motor
    wheel_mass_kg: float = 1.2  # kg, each driven wheel
    ground_clearance_m: float = 0.06  # m, underside of the body above the ground
    # drive: two wheels on the rear axle, a skid in front
    wheel_radius_m: float = 0.10  # m
    wheel_half_width_m: float = 0.03  # m
    track_width_m: float = 0.42  # m, between the wheels' contact patches
    wheel_torque_nm: float = 6.0  # N·m, each motor's limit (forcerange of the actuator)
    wheel_speed_gain: float = 20.0  # N·m·s/rad, the speed controller's proportional gain
    wheel_speed_integral_gain: float = 200.0  # N·m/rad, its integral gain (encoder PI loop)
    wheel_armature_kgm2: float = 0.02  # kg·m², the geared motor's rotor inertia at the wheel
    max_wheel_speed_rad_s: float = 6.0  # rad/s, the motor's speed limit (ctrlrange)
    motor_lag_s: float = 0.0  # s, first-order lag of each wheel's speed set-point; 0: none
    wheel_radius_asymmetry: float = 0.0  # (r_left − r_right) / r; the software assumes r
    skid_forward_m: float = 0.50  # m ahead of the rear axle
    skid_radius_m: float = 0.03  # m, a low-friction front skid (frictionless contact)
    # tyre and ground
    tyre_friction: float = 1.0  # sliding friction coefficient of rubber on grass
    # ground: flat plane, or a heightfield of smooth bumps of this amplitude (m)
    bumps_amplitude_m: float = 0.0  # peak |height|; 0: flat
    bumps_length_m: float = 0.15  # m, correlation length of the bumps
    bumps_seed: int = 0
    # a lawn tilted by this angle (gravity tilted: the station and its camera stand on the
    # same plane), falling towards the azimuth (from +X about +Z)
    slope_deg: float = 0.0
    slope_azimuth_deg: float = 0.0
    # simulation
    timestep_s: float = 0.002  # s, physics step (the issue: 2 ms or finer)
    integrator: str = "Euler"  # MuJoCo's semi-implicit Euler (the speed loop is explicit)
    control_period_s: float = CONTROL_PERIOD_S  # s, 5 Hz commands (= DockingConfig.dt_s)
    command_latency_steps: int = COMMAND_LATENCY_STEPS  # camera, detector, MQTT, driver
    settle_s: float = 0.4  # s of physics at rest before a trial starts

    def __post_init__(self) -> None:
        positive = ("chassis_mass_kg", "wheel_mass_kg", "wheel_radius_m", "track_width_m",
                    "wheel_torque_nm", "wheel_speed_gain", "timestep_s", "control_period_s",
                    "tyre_friction", "bumps_length_m")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"MujocoWorldConfig.{name} must be > 0, got {getattr(self, name)!r}"
                )
        if self.motor_lag_s < 0:
            raise ValueError(f"motor_lag_s must be ≥ 0 s, got {self.motor_lag_s!r}")
        if not abs(self.wheel_radius_asymmetry) < 0.5:
            raise ValueError(f"wheel_radius_asymmetry must be within ±0.5 (a fraction of "
                             f"wheel_radius_m), got {self.wheel_radius_asymmetry!r}")
        if not 0 <= self.slope_deg < 45:
            raise ValueError(f"slope_deg must be in [0, 45)°, got {self.slope_deg!r}")
        if self.bumps_amplitude_m < 0:
            raise ValueError(f"bumps_amplitude_m must be ≥ 0 m, got {self.bumps_amplitude_m!r}")
        ratio = self.control_period_s / self.timestep_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"control_period_s ({self.control_period_s}) must be a whole number of "
                f"timestep_s ({self.timestep_s})"
            )
        if not isinstance(self.command_latency_steps, int) or self.command_latency_steps < 0:
            raise ValueError(
                f"command_latency_steps must be an integer ≥ 0, got {self.command_latency_steps!r}"
            )

    @property
    def wheel_radii_m(self) -> tuple[float, float]:
        """The (left, right) tyres' radii: `wheel_radius_m` split by the asymmetry."""
        half = self.wheel_radius_asymmetry / 2
        return (self.wheel_radius_m * (1 + half), self.wheel_radius_m * (1 - half))

    @property
    def gravity(self) -> tuple[float, float, float]:
        """Gravity (m/s²) in the world frame: straight down, or tilted by the slope."""
        s, a = math.radians(self.slope_deg), math.radians(self.slope_azimuth_deg)
        g = 9.81
        return (g * math.sin(s) * math.cos(a), g * math.sin(s) * math.sin(a), -g * math.cos(s))

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period_s / self.timestep_s)


def check_control_period(world: MujocoWorldConfig, dt_s: float) -> None:
    """Refuse a world whose control period is not the task's (`DockingConfig.dt_s`)."""
    if not math.isclose(world.control_period_s, dt_s, rel_tol=0.0, abs_tol=1e-12):
        raise ValueError(
            f"MujocoWorldConfig.control_period_s ({world.control_period_s} s) differs from "
            f"DockingConfig.dt_s ({dt_s} s): the loop would decide at one rate and the physics "
            "step at another; give both the same period"
        )


@dataclass(frozen=True)
class SceneConfig:
    """How the scene looks (not how it moves): ground texture, sun, body colour."""

    ground_texture: str = "grass"  # one of GROUND_TEXTURES
    texture_seed: int = 0  # procedural textures and the tint of the photographs
    texture_repeat_m: float = 1.0  # m of ground one texture image covers
    sun_azimuth_deg: float = 35.0  # deg, direction the sunlight comes from (about +Z from +X)
    sun_elevation_deg: float = 55.0  # deg above the horizon
    sun_intensity: float = 0.7  # diffuse strength of the sun
    ambient: float = 0.35  # ambient light
    body_rgb: tuple[float, float, float] = (0.85, 0.45, 0.10)  # orange body
    stop_button_rgb: tuple[float, float, float] = (0.85, 0.05, 0.05)
    logo_rgb: tuple[float, float, float] = (0.05, 0.05, 0.05)
    shadow_size: int = 1024  # px of the shadow map (4096 renders 6× slower on llvmpipe)

    def __post_init__(self) -> None:
        if self.ground_texture not in GROUND_TEXTURES:
            raise ValueError(
                f"ground_texture must be one of {GROUND_TEXTURES}, got {self.ground_texture!r}"
            )
