"""Worlds: where a trial runs — a plant, a sensor and their configuration — built by name.

- `training`: the training env (vector), perfect readings, stop at the true Y; inproc; approach.
- `kinematic`: `SimulatedMower` (the reality model); rendered frames through the detector,
  or the installed camera's perfect readings; stop at the observed Y; inproc or mqtt;
  approach, or dock (in process).
- `mujoco`: `MujocoMower` (MuJoCo physics); MuJoCo frames through the detector, or perfect
  readings; stop at the observed Y; inproc or mqtt; approach.

Over MQTT the plant lives in a lockstep mower node on the far side of a real Mosquitto (the
same trials, row for row). `WORLDS` names each world's builder as "module:function",
imported when the world is built: nothing registers itself on import, so `make_world` works
the same in a fresh process. A combination a world does not offer is refused by
`check_combination`, naming it.
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass

from mowerlib.evaluate.runners import TRANSPORTS, LoopSetup
from mowerlib.reality import REALITY_PRESETS, load_reality

__all__ = ["World", "WORLDS", "BEHAVIOURS", "make_world", "check_combination", "combinations"]

BEHAVIOURS = ("approach", "dock")


@dataclass(frozen=True)
class World:
    """A world: the runner that runs its trials (a `RUNNERS` name), its setup (plant and
    sensor configuration; None for the training env, which has its own), the latency the
    loop is configured for, and what it offers."""

    name: str
    runner: str
    setup: LoopSetup | None
    latency_steps: int
    transports: tuple[str, ...]
    behaviours: tuple[str, ...]
    refusals: dict = dataclasses.field(default_factory=dict)  # (transport, behaviour) → why

    def describe(self, transport: str, behaviour: str) -> str:
        if self.setup is None:
            return "training env, perfect readings"
        s = self.setup
        seen = f"detector {s.detector}" if s.detector is not None else "perfect readings"
        reality = next((k for k, v in REALITY_PRESETS.items() if v == s.reality), "custom")
        what = f"{self.name} world, closed loop, {seen}, reality {reality}, transport {transport}"
        return ("docking behaviour around the " if behaviour == "dock" else "") + what


def _training(detector=None, style=None, reality="ideal", control=None, install=None,
              camera=None, bumps_m=0.0, workers=None, dynamics=None,
              variation=None, light=None) -> World:  # fmt: skip
    given = {"detector": detector, "style": style, "install": install, "camera": camera,
             "control": control, "bumps_m": bumps_m or None, "workers": workers,
             "dynamics": dynamics, "variation": variation, "light": light,
             "reality": None if str(reality) == "ideal" else reality}  # fmt: skip
    _refuse_options("training", given)
    why = ("the training env (perfect readings, no reality model) has no transport: use the "
           "kinematic world (the closed loop; `evaluate --loop`, --reality or --detector)")
    return World("training", "vector", None, 0, ("inproc",), ("approach",),
                 {("mqtt", "approach"): why, ("inproc", "dock"): "the docking behaviour "
                  "runs in the closed loop: use the kinematic world"})  # fmt: skip


def _kinematic(detector=None, style=None, reality="ideal", control=None, install=None,
               camera=None, bumps_m=0.0, workers=None, dynamics=None,
               variation=None, light=None) -> World:  # fmt: skip
    _refuse_options("kinematic", {"bumps_m": bumps_m or None, "variation": variation})
    reality = load_reality(reality)
    setup = LoopSetup(detector=detector, style=style or "field", reality=reality,
                      install=install, camera=camera, workers=workers, dynamics=dynamics,
                      light=light or "daytime",
                      **({"control": control} if control is not None else {}))  # fmt: skip
    why = ("over the lockstep node a trial does not go on after its first stop as in process "
           "(an undock after a dock ended 5 mm from the in-process one), so the behaviour's "
           "retries would differ; over MQTT the behaviour is `mowerlib dock --serve`")
    refusals = {("mqtt", "dock"): why}
    if dynamics is not None:  # the plant of the runner "loop" in process only
        refusals.update({(t, b): "drive dynamics are an option of the approach in process "
                         "(the lockstep node's and the behaviour's mowers have none)"
                         for t, b in (("mqtt", "approach"), ("mqtt", "dock"),
                                      ("inproc", "dock"))})  # fmt: skip
    return World("kinematic", "loop", setup, reality.latency_steps, TRANSPORTS, BEHAVIOURS,
                 refusals)  # fmt: skip


def _mujoco(detector=None, style=None, reality="default", control=None, install=None,
            camera=None, bumps_m: float = 0.0, workers=None, dynamics=None,
            variation=None, light=None) -> World:  # fmt: skip
    """The MuJoCo world: its setup (`mowerlib.evaluate.mujoco.mujoco_setup`; `variation` a
    named physics variation), the loop configured for the world's command latency."""
    from mowerlib.evaluate.mujoco import mujoco_setup

    # its physics is its dynamics; its scene's sun is `SceneConfig`'s
    _refuse_options("mujoco", {"dynamics": dynamics, "light": light})
    if style is not None:
        raise ValueError(f"world 'mujoco' takes no style (given: style={style!r}): MuJoCo "
                         "renders its own scene")  # fmt: skip
    setup = mujoco_setup(detector, reality, bumps_m, control=control, install=install,
                         camera=camera, workers=workers, variation=variation)  # fmt: skip
    why = ("the docking behaviour is not built for the MuJoCo world (no charging contact "
           "there yet)")
    return World("mujoco", "mujoco", setup, setup.world.command_latency_steps,
                 ("inproc", "mqtt"), ("approach",),
                 {("inproc", "dock"): why, ("mqtt", "dock"): why})  # fmt: skip


def _refuse_options(world: str, given: dict) -> None:
    bad = sorted(k for k, v in given.items() if v is not None)
    if bad:
        raise ValueError(f"world {world!r} takes no {', '.join(bad)} (given: "
                         f"{', '.join(f'{k}={given[k]!r}' for k in bad)})")  # fmt: skip


WORLDS = {
    "training": "mowerlib.evaluate.worlds:_training",
    "kinematic": "mowerlib.evaluate.worlds:_kinematic",
    "mujoco": "mowerlib.evaluate.worlds:_mujoco",
}
"""World name → its builder, "module:function" (keyword options as `make_world`'s)."""


def make_world(name: str, **options) -> World:
    """The world `name` with `options`: detector (weights or a detector), style, reality
    (ideal | default | a file | a RealityConfig), control, install and camera
    (`GeometryConfig`s: the camera as installed, what the software knows of it), bumps_m
    (MuJoCo's ground), variation (MuJoCo's physics: `mowerlib.world.mujoco.variations`),
    workers (processes for in-process trials, `mowerlib.evaluate.pool`;
    None: one per CPU), dynamics (the kinematic plant's drive dynamics, `LoopSetup`), light
    (the kinematic world's field frames: daytime, dusk, whole-day); an
    option a world does not take is refused, naming it."""
    if name not in WORLDS:
        raise ValueError(f"unknown world {name!r}; known worlds: {sorted(WORLDS)}")
    module, attr = WORLDS[name].split(":")
    return getattr(importlib.import_module(module), attr)(**options)


def check_combination(world: World, transport: str, behaviour: str) -> None:
    """Refuse, naming it, a world × transport × behaviour the world does not run."""
    if transport not in TRANSPORTS:
        raise ValueError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
    if behaviour not in BEHAVIOURS:
        raise ValueError(f"behaviour must be one of {BEHAVIOURS}, got {behaviour!r}")
    combination = f"world {world.name!r} × transport {transport!r} × behaviour {behaviour!r}"
    why = world.refusals.get((transport, behaviour))
    if why is None and transport not in world.transports:
        why = f"the world's transports are {world.transports}"
    if why is None and behaviour not in world.behaviours:
        why = f"the world's behaviours are {world.behaviours}"
    if why is not None:
        raise ValueError(f"{combination} is refused: {why}")


def combinations() -> list[tuple[str, str, str, str | None]]:
    """Every world × transport × behaviour: (world, transport, behaviour, None if it runs,
    else why not), the worlds built with their defaults."""
    out = []
    for name in WORLDS:
        world = make_world(name)
        for transport in TRANSPORTS:
            for behaviour in BEHAVIOURS:
                try:
                    check_combination(world, transport, behaviour)
                    out.append((name, transport, behaviour, None))
                except ValueError as exc:
                    out.append((name, transport, behaviour, str(exc)))
    return out
