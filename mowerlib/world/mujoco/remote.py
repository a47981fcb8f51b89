"""The MuJoCo world over MQTT: the mower node hosts the physics, the station renders.

In lockstep (`mowerlib.mqtt.lockstep`) the plant lives in the mower node on the far side of
Mosquitto. For the MuJoCo world a sim reset carries the world's configuration
(`world_message`: the installed camera, `MujocoWorldConfig`, `SceneConfig`, as the fields
that differ from their defaults); the node builds the same scene (`node_plant`, cached per
configuration) and a `MujocoMower` at the start pose, and each state it publishes carries
the mower's generalized positions (`qpos`) after the step. The station's side sets them into
its own copy of the scene (`RemoteBody`) and renders the frame from there: positions are
all a frame depends on, and `MujocoMower` leaves its data at `mj_forward` of them, so the
frames, the detections and the trajectory are those of the in-process run, bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from mowerlib.geometry import GeometryConfig
from mowerlib.world.mujoco.config import MujocoWorldConfig, SceneConfig

__all__ = ["world_message", "scene_from_message", "node_plant", "RemoteBody"]

_PARTS = {"geometry": GeometryConfig, "world": MujocoWorldConfig, "scene": SceneConfig}
_SCENES: dict[str, Any] = {}  # the node's compiled scenes, by configuration


def _changed(config) -> dict:
    """The fields of a dataclass that differ from its defaults, JSON-ready (tuples as lists)."""
    default = type(config)()
    return {f.name: list(v) if isinstance(v, tuple) else v
            for f in dataclasses.fields(config)
            if (v := getattr(config, f.name)) != getattr(default, f.name)}  # fmt: skip


def world_message(installed: GeometryConfig, world: MujocoWorldConfig,
                  scene: SceneConfig) -> dict:  # fmt: skip
    """A sim reset's `world`: the MuJoCo world as the fields that differ from the defaults."""
    return {"kind": "mujoco", "geometry": _changed(installed), "world": _changed(world),
            "scene": _changed(scene)}  # fmt: skip


def scene_from_message(world: dict):
    """The compiled scene (`MowerModel`) a sim reset's `world` names; ValueError naming the
    field when it is not one the configurations have or a value they refuse."""
    from mowerlib.world.mujoco.model import build_model

    if world.get("kind") != "mujoco":
        raise ValueError(f"world.kind must be 'mujoco', got {world.get('kind')!r}")
    unknown = sorted(set(world) - {"kind", *_PARTS})
    if unknown:
        raise ValueError(f"world: unknown parts {unknown}; known: {sorted(_PARTS)}")
    key = json.dumps(world, sort_keys=True)
    if key not in _SCENES:
        configs = {}
        for part, cls in _PARTS.items():
            fields = world.get(part) or {}
            names = {f.name for f in dataclasses.fields(cls)}
            if set(fields) - names:
                raise ValueError(f"world.{part}: unknown fields {sorted(set(fields) - names)}")
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
            try:
                configs[part] = cls(**values)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"world.{part}: {exc}") from None
        _SCENES.clear()  # one world at a time: a compiled scene holds textures and a hfield
        _SCENES[key] = build_model(configs["geometry"], configs["world"], configs["scene"])
    return _SCENES[key]


def node_plant(world: dict, pose):
    """The node's plant for a sim reset with a MuJoCo `world`, at `pose` (X m, Y m, θ rad)."""
    from mowerlib.world.mujoco.plant import MujocoMower

    return MujocoMower(tuple(float(p) for p in pose), scene_from_message(world))


class RemoteBody:
    """The station's copy of the mower: `data` holds the positions the plant last reported
    (`plant.body`), brought forward (`mj_forward`) — what `MujocoCamera` renders."""

    def __init__(self, scene, plant) -> None:
        from mowerlib.world.mujoco.model import import_mujoco

        self.mujoco = import_mujoco()
        self.model = scene.model
        self._data = self.mujoco.MjData(self.model)
        self.plant = plant
        self._shown = None

    @property
    def data(self):
        body = self.plant.body
        if body is None:
            raise RuntimeError("the mower node reported no body state: is its plant MuJoCo's?")
        if body is not self._shown:
            self._data.qpos[:] = body
            self.mujoco.mj_forward(self.model, self._data)
            self._shown = body
        return self._data
