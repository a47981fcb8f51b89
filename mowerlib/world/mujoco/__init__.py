"""The MuJoCo world: an independent "hardware" for the 90 trials (issue 10).

Real physics (wheels on hinges driven by torque-limited velocity motors, tyre friction on a
flat or bumpy ground, a 20 kg body) and a real 3D renderer (MuJoCo's OpenGL, headless on EGL)
stand where the kinematic simulator's unicycle and renderers stand. Nothing here was tuned on
docking trials; only the MuJoCo detector learns from its images, as the paper's did from
real photographs.

- `model`: the MJCF scene generated from `GeometryConfig` (`build_model`)
- `plant`: `MujocoMower`, the closed loop's plant
- `camera`: `StationCamera` (RGB and segmentation labels), `MujocoCamera` (the loop's sensor)

Rendering is headless by default: `MUJOCO_GL=egl` is set (when unset) before MuJoCo loads,
since MuJoCo picks its OpenGL backend once, at import.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from mowerlib.world.mujoco.camera import MujocoCamera, StationCamera, segmentation_boxes
from mowerlib.world.mujoco.config import GROUND_TEXTURES, MujocoWorldConfig, SceneConfig
from mowerlib.world.mujoco.model import build_model, mjcf_xml
from mowerlib.world.mujoco.plant import MujocoMower

__all__ = [
    "GROUND_TEXTURES",
    "MujocoWorldConfig",
    "SceneConfig",
    "build_model",
    "mjcf_xml",
    "MujocoMower",
    "StationCamera",
    "MujocoCamera",
    "segmentation_boxes",
]
