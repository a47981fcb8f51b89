"""The `"mujoco"` runner: the trials of a protocol in the MuJoCo world, through the same
closed loop as the `"loop"` runner (`run_closed_loop(loop, plant, sensor)`), with
`MujocoMower` as the plant and `MujocoCamera` (the detector in the loop) or the installed
camera's perfect readings as the sensor.

`mowerlib.evaluate.runners.RUNNERS` names it ("mowerlib.evaluate.mujoco:run_mujoco",
imported on first look-up), so `run_protocol(..., runner="mujoco", setup=MujocoSetup(...))`
works in a fresh process, and `mowerlib.evaluate.run(world="mujoco")` reaches it
(`mujoco_setup` builds its setup). It lives in `evaluate`, not in `mowerlib.world.mujoco`,
so that the world (physics, rendering) imports nothing of the evaluation.

What the world takes from the reality model: the camera's mounting error (drawn once per
run, as for the "loop" runner), the sensor noise on the frames and the hand's placement
error at each start (`placed_start`, per trial). What it does not: gain
error, velocity and heading-rate noise, the deadband and the latency are the kinematic
plant's stand-ins for what MuJoCo's physics and `MujocoWorldConfig.command_latency_steps`
model here. Over MQTT (`transport="mqtt"`) the lockstep mower node hosts the same
`MujocoMower` and reports its body with each state; the camera renders the reported body
(`mowerlib.world.mujoco.remote`), and the trials are those of the in-process run.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any

from mowerlib.control import ControlConfig, ControlLoop, run_closed_loop
from mowerlib.control.loop import drive_together
from mowerlib.core import policy_commands
from mowerlib.evaluate.metrics import TrialResult
from mowerlib.evaluate.pool import run_in_workers, worker_count
from mowerlib.evaluate.setup import LoopSetup, installed_camera, lockstep_rig
from mowerlib.reality import load_reality, placed_start
from mowerlib.world.mujoco.camera import MujocoCamera, StationCamera
from mowerlib.world.mujoco.config import MujocoWorldConfig, SceneConfig, check_control_period
from mowerlib.world.mujoco.model import build_model
from mowerlib.world.mujoco.plant import MujocoMower
from mowerlib.world.mujoco.remote import RemoteBody, world_message
from mowerlib.world.mujoco.variations import variation_world

__all__ = ["MujocoSetup", "mujoco_setup", "run_mujoco", "run_mujoco_serial", "describe_mujoco"]

_LOOP_ENDS = {"observed_y": "docked", "markers_lost": "failed", "max_steps": "time_limit"}


@dataclass(frozen=True)
class MujocoSetup(LoopSetup):
    """A `LoopSetup` (detector, reality for the camera, control) in the MuJoCo world, with
    the world's physics and look; the setup the `"mujoco"` runner takes."""

    world: MujocoWorldConfig = field(default_factory=MujocoWorldConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)


def mujoco_setup(
    detector=None, reality: str = "default", bumps_m: float = 0.0,
    control: ControlConfig | None = None, scene: SceneConfig | None = None,
    install=None, camera=None, transport: str = "inproc", broker: str | None = None,
    workers: int | None = None, variation: str | None = None,
) -> MujocoSetup:  # fmt: skip
    """The setup of a MuJoCo evaluation: flat ground, or bumps of `bumps_m` peak height;
    `variation`: a named physics variation (`mowerlib.world.mujoco.variations`);
    `install` / `camera`: the camera as installed and what the software knows of it (as
    `LoopSetup`'s, `GeometryConfig`s); `transport="mqtt"`: the mower node hosts the physics,
    through a private Mosquitto (or the lockstep node at `broker`)."""
    if bumps_m and variation not in (None, "nominal"):
        raise ValueError(f"give bumps_m ({bumps_m!r}) or a variation ({variation!r}), not "
                         "both: the variation sets the world's physics")  # fmt: skip
    world = variation_world(variation, MujocoWorldConfig(bumps_amplitude_m=bumps_m))
    control = control or ControlConfig(assumed_latency_steps=world.command_latency_steps)
    return MujocoSetup(detector=detector, reality=load_reality(reality), control=control,
                       install=install, camera=camera, world=world,
                       scene=scene or SceneConfig(), transport=transport,
                       broker=broker, workers=workers)  # fmt: skip


class _PolicyFunction:
    """A bare policy function (observation → action index) as the loop's policy object; a
    bound `Policy.act` keeps its policy's `observation_commands` (the loop builds them)."""

    def __init__(self, fn) -> None:
        self.act = fn
        self.observation_commands = policy_commands(fn)


def run_mujoco(
    policy: Any, trials, docking, max_steps: int, setup: MujocoSetup | LoopSetup | None = None,
    run_seed: int = 0, *, together: bool = True,
) -> list[TrialResult]:  # fmt: skip
    """Every trial in the MuJoCo world; the final pose is where the mower comes to rest.
    In process the trials are stepped together (one renderer, one detector batch per
    control period) and spread over `worker_count` processes (`setup.workers`); with
    `together=False` (runner "mujoco-serial", the reference) and over MQTT one at a time
    here. The same trials, bit for bit, either way."""
    if not isinstance(setup, MujocoSetup):  # a plain LoopSetup: the default world
        fields = {f.name: getattr(setup, f.name) for f in dataclasses.fields(LoopSetup)}
        setup = MujocoSetup(**fields) if setup is not None else MujocoSetup()
    workers = worker_count(setup, len(trials), policy) if together else 1
    if workers > 1:  # each worker builds its own scene and renderer
        return run_in_workers(run_mujoco, workers, policy, trials, docking, max_steps, setup,
                              run_seed)  # fmt: skip
    if not hasattr(policy, "act"):
        policy = _PolicyFunction(policy)
    loop_setup = setup
    detector = loop_setup.detector
    if isinstance(detector, str | os.PathLike):
        from mowerlib.detect.infer import MarkerDetector

        detector = MarkerDetector.load(detector)
    reality = loop_setup.reality
    # the camera as installed (nominal + a mounting error per run, or `install`), what the
    # software estimates with (nominal, or a `camera` file) and the training camera
    installed, geometry, training = installed_camera(loop_setup, docking.geometry, run_seed)
    check_control_period(setup.world, docking.dt_s)
    scene = build_model(installed, setup.world, setup.scene)
    camera = StationCamera(scene) if detector is not None else None
    control = dataclasses.replace(loop_setup.control, max_steps=max_steps, dt_s=docking.dt_s)
    target_y = float(geometry.target_pose[1])
    world = world_message(installed, setup.world, setup.scene)

    def loop() -> ControlLoop:
        return ControlLoop(policy, docking.action_array, geometry, detector, control, training)

    outcomes = []
    try:
        with lockstep_rig(loop_setup) as rig:
            if rig is None and together:  # one renderer, one detector batch per period
                mowers = [MujocoMower(placed_start(t, reality), scene) for t in trials]
                sensors = [_sensor(camera, m, installed, reality, t)
                           for m, t in zip(mowers, trials, strict=True)]  # fmt: skip
                outcomes = drive_together([loop() for _ in trials], mowers, sensors,
                                          getattr(detector, "readings_batch", None))  # fmt: skip
            for t in trials if rig is not None or not together else ():
                if rig is None:
                    mower = body = MujocoMower(placed_start(t, reality), scene)
                else:  # the node's MuJoCo mower; the camera renders the body it reports
                    mower = rig.plant(placed_start(t, reality), reality, t.seed, world)
                    body = RemoteBody(scene, mower)
                outcomes.append(
                    run_closed_loop(loop(), mower, _sensor(camera, body, installed, reality, t))
                )
    finally:
        if camera is not None:
            camera.close()
    results = []
    for t, out in zip(trials, outcomes, strict=True):
        x, y, th = out.final_pose
        moves = out.steps - 1  # frames seen, less the last one that decided the stop
        end = _LOOP_ENDS.get(out.reason, out.reason)
        results.append(TrialResult(t, x, y, math.degrees(th), moves, end, target_y))
    return results


def run_mujoco_serial(*args, **kwargs) -> list[TrialResult]:
    """The MuJoCo trials one at a time in this process (the reference)."""
    return run_mujoco(*args, **kwargs, together=False)


def _sensor(camera, body, installed, reality, trial):
    """The frames of `body` (the detector in the loop), or the installed camera's perfect
    readings of the plant's pose."""
    if camera is not None:
        return MujocoCamera(camera, body, reality.image_noise_sigma, seed=trial.seed)
    from mowerlib.sim.sensors import TruthReader

    return TruthReader(installed, reality, seed=trial.seed)


def describe_mujoco(setup: MujocoSetup) -> dict:
    """A JSON-ready description of the world (for summary.json)."""
    return {
        "world": "mujoco",
        "physics": dataclasses.asdict(setup.world),
        "scene": dataclasses.asdict(setup.scene),
        "from_reality": ["camera mounting error", "image_noise_sigma", "placement"],
    }
