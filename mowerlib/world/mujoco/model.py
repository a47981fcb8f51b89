"""The MJCF model of the docking scene, generated from `GeometryConfig` and the world's
settings, and compiled with its ground texture and heightfield filled in.

Frames: the world is DESIGN.md's (X lateral, Y toward the station, Z up, metres). The mower
body's own frame has its origin at the rear-axle midpoint at wheel-centre height, x forward,
y to the left, z up; the body's yaw is θ + 90° (θ is measured from +Y). The station camera is
MuJoCo's camera convention (looking along its −z, x to the image's right, y up), placed from
the same rotation `Geometry` projects with, so the two are one camera.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np

from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.world.mujoco.config import MujocoWorldConfig, SceneConfig
from mowerlib.world.mujoco.textures import TEXTURE_SIZE, ground_texture

__all__ = [
    "mjcf_xml",
    "build_model",
    "MowerModel",
    "CAMERA_NAME",
    "MARKER_GEOMS",
    "LABEL_SUPERSAMPLE",
    "import_mujoco",
]

CAMERA_NAME = "station_camera"
MARKER_GEOMS = ("stop_button", "logo")  # class ids 0 and 1
LABEL_SUPERSAMPLE = 2  # segmentation for labels renders at 2× the image's resolution
MARKER_HALF_THICKNESS_M = 0.0005  # thin plates whose top face is the configured top surface
# the bumpy ground's heightfield: extent and resolution. It covers the workspace (the trials
# and the dataset's poses) with margin. It collides but is not drawn (geom group 3): the
# camera sees the textured plane at its mean height, because a heightfield renders 3–8×
# slower on a software rasteriser and 1 cm of relief is under a pixel of parallax from the
# station camera; the mower's pitch and roll on the bumps are drawn.
HFIELD_HALF_X_M = 2.0
HFIELD_HALF_Y_M = 2.0
HFIELD_CENTER_Y_M = 0.3
HFIELD_CELL_M = 0.04


def import_mujoco():
    """`mujoco` (headless: `MUJOCO_GL=egl` unless set), or an error that says how to
    install it."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - pinned in environment.txt
        raise ImportError(
            "the MuJoCo world needs the mujoco package: pip install mujoco (pinned in "
            "environment.txt); headless rendering needs MUJOCO_GL=egl and Mesa's EGL "
            "(apt-get install libegl1 libgl1-mesa-dri)"
        ) from exc
    return mujoco


def _f(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(values))


def _camera_xml(cfg: GeometryConfig) -> str:
    cam = Geometry(cfg).camera
    right, down = cam.rotation[0], cam.rotation[1]
    fovy = math.degrees(2 * math.atan(cam.tan_half_h))
    return (f'<camera name="{CAMERA_NAME}" pos="{_f(cam.position)}" '
            f'xyaxes="{_f(np.concatenate([right, -down]))}" fovy="{fovy:.12g}"/>')  # fmt: skip


def _sun_xml(scene: SceneConfig) -> str:
    az, el = math.radians(scene.sun_azimuth_deg), math.radians(scene.sun_elevation_deg)
    toward_sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    s = scene.sun_intensity
    return (f'<light name="sun" directional="true" castshadow="true" '
            f'pos="{_f(4 * toward_sun)}" dir="{_f(-toward_sun)}" diffuse="{_f([s] * 3)}" '
            'specular="0.15 0.15 0.15"/>')  # fmt: skip


def mjcf_xml(
    geometry: GeometryConfig | None = None,
    world: MujocoWorldConfig | None = None,
    scene: SceneConfig | None = None,
    clutter: int = 0,
) -> str:
    """The scene's MJCF text (ground texture pixels and heights are filled by `build_model`).

    `clutter` adds that many small objects (balls, sticks) and one leaf, all without
    contacts and parked below the ground: the dataset moves them into view per image."""
    g = geometry or GeometryConfig()
    w = world or MujocoWorldConfig()
    scene = scene or SceneConfig()
    r = w.wheel_radius_m
    # chassis box in the body frame (ground at z = −r)
    top = g.mower_top_height_m - MARKER_HALF_THICKNESS_M
    bottom = w.ground_clearance_m
    chassis_pos = [g.mower_length_m / 2 - g.mower_rear_overhang_m, 0, (top + bottom) / 2 - r]
    chassis_size = [g.mower_length_m / 2, g.mower_width_m / 2, (top - bottom) / 2]
    marker_z = g.mower_top_height_m - MARKER_HALF_THICKNESS_M - r
    markers = []
    for name, fwd, length, width, rgb in (
        (MARKER_GEOMS[0], g.marker1_forward_m, g.marker1_length_m, g.marker1_width_m,
         scene.stop_button_rgb),
        (MARKER_GEOMS[1], g.marker2_forward_m, g.marker2_length_m, g.marker2_width_m,
         scene.logo_rgb),
    ):  # fmt: skip
        markers.append(
            f'<geom name="{name}" type="box" pos="{_f([fwd, 0, marker_z])}" '
            f'size="{_f([length / 2, width / 2, MARKER_HALF_THICKNESS_M])}" rgba="{_f(rgb)} 1" '
            'contype="0" conaffinity="0" mass="0.001"/>'
        )
    wheels, motors = [], []
    for (side, sign), radius in zip((("left", 1), ("right", -1)), w.wheel_radii_m, strict=True):
        wheels.append(
            f'<body name="{side}_wheel" pos="0 {sign * w.track_width_m / 2:.9g} 0">'
            f'<joint name="{side}_wheel" type="hinge" axis="0 1 0" damping="0.01" '
            f'armature="{w.wheel_armature_kgm2}"/>'
            f'<geom name="{side}_tyre" type="cylinder" size="{_f([radius, w.wheel_half_width_m])}" '
            f'quat="0.70710678 0.70710678 0 0" mass="{w.wheel_mass_kg}" '
            f'friction="{w.tyre_friction} 0.01 0.001" rgba="0.1 0.1 0.1 1"/></body>'
        )
        motors.append(
            f'<motor name="{side}_motor" joint="{side}_wheel" '
            f'ctrlrange="{_f([-w.wheel_torque_nm, w.wheel_torque_nm])}"/>'
        )
    if w.bumps_amplitude_m > 0:
        amp = w.bumps_amplitude_m
        nrow = round(2 * HFIELD_HALF_Y_M / HFIELD_CELL_M) + 1
        ncol = round(2 * HFIELD_HALF_X_M / HFIELD_CELL_M) + 1
        hfield = (f'<hfield name="bumps" nrow="{nrow}" ncol="{ncol}" '
                  f'size="{_f([HFIELD_HALF_X_M, HFIELD_HALF_Y_M, 2 * amp, 0.1])}"/>')  # fmt: skip
        ground = (f'<geom name="ground" type="hfield" hfield="bumps" group="3" '
                  f'rgba="0.4 0.5 0.3 1" pos="0 {HFIELD_CENTER_Y_M} {-amp:.9g}" '
                  f'friction="{w.tyre_friction} 0.01 0.001"/>'
                  f'<geom name="ground_view" type="plane" size="0 0 0.05" material="ground" '
                  f'contype="0" conaffinity="0"/>')  # fmt: skip
    else:
        hfield = ""
        ground = (f'<geom name="ground" type="plane" size="0 0 0.05" material="ground" '
                  f'friction="{w.tyre_friction} 0.01 0.001"/>')  # fmt: skip
    repeat = 1.0 / scene.texture_repeat_m
    amb = scene.ambient
    skid_z = w.skid_radius_m - r
    total_mass = w.chassis_mass_kg + 2 * w.wheel_mass_kg
    parked = 'contype="0" conaffinity="0" pos="0 0 -5"'
    gravity = f' gravity="{_f(w.gravity)}"' if w.slope_deg else ""  # default: MuJoCo's own
    extras = "".join(
        f'<geom name="clutter{k}" type="{("sphere", "capsule")[k % 2]}" '
        f'size="{("0.04", "0.015 0.12")[k % 2]}" {parked} euler="0 1.5708 {k}"/>'
        for k in range(clutter)
    )
    if clutter:
        extras += f'<geom name="leaf" type="ellipsoid" size="0.045 0.03 0.003" {parked}/>'
    return f"""<mujoco model="mower_docking">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{w.timestep_s:.9g}" integrator="{w.integrator}" cone="elliptic" impratio="10"{gravity}/>
  <statistic center="0 0.6 0.3" extent="3"/>
  <visual>
    <global offwidth="{g.image_width * LABEL_SUPERSAMPLE}" offheight="{g.image_height * LABEL_SUPERSAMPLE}"/>
    <quality shadowsize="{scene.shadow_size}" offsamples="0"/>
    <headlight ambient="{_f([amb] * 3)}" diffuse="0.15 0.15 0.15" specular="0 0 0"/>
    <map znear="0.02" zfar="30" shadowclip="3"/>
  </visual>
  <asset>
    <texture name="ground" type="2d" builtin="flat" width="{TEXTURE_SIZE}" height="{TEXTURE_SIZE}" rgb1="0.5 0.5 0.5"/>
    <material name="ground" texture="ground" texrepeat="{repeat:.9g} {repeat:.9g}" texuniform="true" specular="0.05" shininess="0.1"/>
    {hfield}
  </asset>
  <worldbody>
    {_sun_xml(scene)}
    {ground}
    <geom name="station_plate" type="box" pos="0 2.05 0.005" size="0.40 0.35 0.005" rgba="0.25 0.25 0.28 1"/>
    <geom name="station_post" type="box" pos="{g.camera_x_m:.9g} {g.camera_y_m + 0.06:.9g} {g.camera_height_m / 2:.9g}" size="0.03 0.03 {g.camera_height_m / 2:.9g}" rgba="0.3 0.3 0.3 1"/>
    {_camera_xml(g)}
    {extras}
    <body name="mower" pos="0 0 {r + 0.01:.9g}">
      <freejoint name="mower"/>
      <geom name="chassis" type="box" pos="{_f(chassis_pos)}" size="{_f(chassis_size)}" mass="{w.chassis_mass_kg}" rgba="{_f(scene.body_rgb)} 1"/>
      {"".join(markers)}
      <geom name="skid" type="sphere" pos="{_f([w.skid_forward_m, 0, skid_z])}" size="{w.skid_radius_m}" condim="1" priority="1" mass="0.1" rgba="0.2 0.2 0.2 1"/>
      {"".join(wheels)}
    </body>
  </worldbody>
  <actuator>
    {"".join(motors)}
  </actuator>
  <custom><numeric name="total_mass_kg" data="{total_mass:.9g}"/></custom>
</mujoco>
"""  # noqa: E501  (MJCF reads best one element a line)


def bump_heights(world: MujocoWorldConfig, nrow: int, ncol: int) -> np.ndarray:
    """Smooth random heights (nrow, ncol) in metres, peak |h| = the amplitude, seeded."""
    rng = np.random.default_rng([world.bumps_seed, 41])
    noise = rng.normal(0, 1, (nrow, ncol)).astype(np.float64)
    sigma_px = world.bumps_length_m / HFIELD_CELL_M
    smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=sigma_px, sigmaY=sigma_px,
                              borderType=cv2.BORDER_REFLECT)  # fmt: skip
    smooth -= smooth.mean()
    return smooth * (world.bumps_amplitude_m / np.abs(smooth).max())


@dataclass
class MowerModel:
    """A compiled scene: the MjModel, its ids, and the ground heights (bumpy ground)."""

    model: object  # mujoco.MjModel
    geometry: GeometryConfig
    world: MujocoWorldConfig
    scene: SceneConfig
    heights: np.ndarray | None  # (nrow, ncol) m, or None on flat ground

    def __post_init__(self) -> None:
        mujoco = import_mujoco()
        m = self.model
        self.mower_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "mower")
        self.marker_geoms = tuple(
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in MARKER_GEOMS
        )
        self.camera = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        geom = mujoco.mjtObj.mjOBJ_GEOM
        self.chassis_geom = mujoco.mj_name2id(m, geom, "chassis")
        names = [mujoco.mj_id2name(m, geom, i) for i in range(m.ngeom)]
        self.clutter_geoms = tuple(i for i, n in enumerate(names) if n and n.startswith("clutter"))
        self.leaf_geom = names.index("leaf") if "leaf" in names else -1
        self.free_qpos = int(
            m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "mower")]
        )
        self.free_qvel = int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "mower")])

    def ground_height(self, x: float, y: float) -> float:
        """Ground height (m) under a world point (bilinear on the heightfield; 0 when flat)."""
        if self.heights is None:
            return 0.0
        nrow, ncol = self.heights.shape
        cx = (x + HFIELD_HALF_X_M) / (2 * HFIELD_HALF_X_M) * (ncol - 1)
        cy = (y - HFIELD_CENTER_Y_M + HFIELD_HALF_Y_M) / (2 * HFIELD_HALF_Y_M) * (nrow - 1)
        i0 = int(np.clip(math.floor(cy), 0, nrow - 2))
        j0 = int(np.clip(math.floor(cx), 0, ncol - 2))
        fy, fx = cy - i0, cx - j0
        h = self.heights
        return float((1 - fy) * ((1 - fx) * h[i0, j0] + fx * h[i0, j0 + 1])
                     + fy * ((1 - fx) * h[i0 + 1, j0] + fx * h[i0 + 1, j0 + 1]))  # fmt: skip


def build_model(
    geometry: GeometryConfig | None = None,
    world: MujocoWorldConfig | None = None,
    scene: SceneConfig | None = None,
    clutter: int = 0,
) -> MowerModel:
    """Compile the scene and fill in the ground texture and (bumpy ground) the heights."""
    mujoco = import_mujoco()
    geometry = geometry or GeometryConfig()
    world = world or MujocoWorldConfig()
    scene = scene or SceneConfig()
    model = mujoco.MjModel.from_xml_string(mjcf_xml(geometry, world, scene, clutter))
    tex = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "ground")
    adr, size = int(model.tex_adr[tex]), TEXTURE_SIZE * TEXTURE_SIZE * 3
    model.tex_data[adr : adr + size] = ground_texture(
        scene.ground_texture, scene.texture_seed
    ).ravel()
    heights = None
    if world.bumps_amplitude_m > 0:
        nrow, ncol = int(model.hfield_nrow[0]), int(model.hfield_ncol[0])
        heights = bump_heights(world, nrow, ncol)
        amp = world.bumps_amplitude_m
        model.hfield_data[:] = ((heights + amp) / (2 * amp)).astype(np.float32).ravel()
    return MowerModel(model, geometry, world, scene, heights)
