"""The closed loop's "hardware" (`LoopSetup`): how the loop runners (`"loop"`, `"mujoco"`) see
and move the mower, the camera as installed, the sensor of a trial and the MQTT rig.

Below the runners (`mowerlib.evaluate.runners`, `mowerlib.evaluate.mujoco`), which both
build on it; neither imports the other.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mowerlib.control import ControlConfig
from mowerlib.core.dynamics import DynamicsConfig, DynamicsRanges
from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.reality import REALITY_PRESETS, RealityConfig, mounted_camera

__all__ = ["LoopSetup", "TRANSPORTS", "MOUNTING_SEED", "DYNAMICS_SEED", "loop_sensor",
           "installed_camera", "lockstep_rig", "trial_dynamics"]  # fmt: skip

TRANSPORTS = ("inproc", "mqtt")
MOUNTING_SEED = 7  # the installed camera's error: np.random.default_rng([run_seed, 7])
DYNAMICS_SEED = 13  # a trial's drive dynamics from ranges: np.random.default_rng([seed, 13])


@dataclass(frozen=True)
class LoopSetup:
    """How the closed-loop runner sees and moves the mower (the "hardware" of the trials)."""

    detector: Any = None  # a MarkerDetector (or weights path); None: perfect readings
    style: str = "field"  # camera image style when a detector is in the loop
    reality: RealityConfig = field(default_factory=lambda: REALITY_PRESETS["default"])
    control: ControlConfig = field(default_factory=ControlConfig)
    transport: str = "inproc"  # "inproc", or "mqtt" (lockstep through a real Mosquitto)
    broker: str | None = None  # HOST:PORT of a broker with a lockstep node; None: start one
    install: GeometryConfig | None = None  # the camera as installed (None: nominal + the
    # reality model's mounting error); `camera`: what the software knows of it (a camera
    # file from `mowerlib calibrate`; None: the nominal camera). With `camera` the loop
    # estimates with it and re-projects into the training camera for the policy.
    camera: GeometryConfig | None = None
    # processes the in-process trials are spread over (`mowerlib.evaluate.pool`); None: one
    # per CPU (at most one per 8 trials), 1: this process. Not part of the record: the
    # trials are the same, bit for bit, for any count.
    workers: int | None = None
    # the kinematic plant's drive dynamics (`mowerlib.core.dynamics`): a `DynamicsConfig`
    # (floats), or `DynamicsRanges` drawn per trial (`trial_dynamics`); None: none
    dynamics: DynamicsConfig | DynamicsRanges | None = None
    # the sun elevations of the field-style frames (`mowerlib.sim.daylight.LIGHTS`):
    # "daytime" (Table I's conditions), "dusk" or "whole-day"
    light: str = "daytime"

    def __post_init__(self) -> None:
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got {self.transport!r}")
        if self.style not in ("sim", "field"):
            raise ValueError(f"style must be 'sim' or 'field', got {self.style!r}")
        from mowerlib.sim.daylight import LIGHTS

        if self.light not in LIGHTS:
            raise ValueError(f"light must be one of {sorted(LIGHTS)}, got {self.light!r}")
        d = self.dynamics
        if not (d is None or isinstance(d, DynamicsRanges) or (isinstance(d, DynamicsConfig)
                and all(np.ndim(v) == 0 for v in vars(d).values()))):  # fmt: skip
            raise ValueError(f"dynamics must be None, DynamicsRanges or a DynamicsConfig of "
                             f"floats (one mower's), got {d!r}")  # fmt: skip
        if d is not None and self.transport != "inproc":
            raise ValueError(f"drive dynamics run in process only (the lockstep node's mower has "
                             f"none), got transport {self.transport!r}")  # fmt: skip


def trial_dynamics(setup: LoopSetup, seed: int) -> DynamicsConfig | None:
    """The drive dynamics of the trial seeded `seed`: the setup's config, or one drawn from
    its ranges by `np.random.default_rng([seed, DYNAMICS_SEED])` (the plant's own generator
    untouched, so the trial's other draws stay as without dynamics)."""
    dynamics = setup.dynamics
    if isinstance(dynamics, DynamicsRanges):
        return dynamics.sample(np.random.default_rng([seed, DYNAMICS_SEED]), 1).at(0)
    return dynamics


def loop_sensor(setup: LoopSetup, installed: GeometryConfig, seed: int):
    """The loop runner's sensor for one trial: frames of the installed camera (with the
    detector as the loop's reader), or its perfect readings."""
    from mowerlib.sim.sensors import RenderedCamera, TruthReader

    if setup.detector is not None:
        return RenderedCamera(setup.style, installed, seed=seed,
                              image_noise_sigma=setup.reality.image_noise_sigma,
                              light=setup.light)  # fmt: skip
    return TruthReader(installed, setup.reality, seed=seed)


def installed_camera(setup: LoopSetup, nominal: GeometryConfig, run_seed: int):
    """(the camera as installed, the `Geometry` the software estimates with, the training
    camera for re-projection or None)."""
    installed = setup.install
    if installed is None:
        rng = np.random.default_rng([run_seed, MOUNTING_SEED])
        installed = mounted_camera(nominal, setup.reality, rng)
    if setup.camera is None:
        return installed, Geometry(nominal), None  # the software assumes the nominal camera
    return installed, Geometry(setup.camera), Geometry(nominal)


def lockstep_rig(setup: LoopSetup):
    """The rig a "mqtt" transport runs through (a context manager), None in process."""
    if setup.transport != "mqtt":
        return contextlib.nullcontext()
    from mowerlib.mqtt.lockstep import LockstepRig

    if not setup.broker:
        return LockstepRig()
    from mowerlib.mqtt.transport import read_password

    # the controller's password of an external broker: $MOWERLIB_MQTT_PASSWORD
    return LockstepRig.for_broker(setup.broker, read_password(None, None))
