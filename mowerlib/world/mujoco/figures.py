"""Figures of the MuJoCo world for notebook 04: its frame beside the kinematic simulator's
views (Fig. 2 style), and the detectors' transfer gap on MuJoCo test images."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.world.mujoco.camera import StationCamera
from mowerlib.world.mujoco.model import build_model
from mowerlib.world.mujoco.plant import MujocoMower

__all__ = ["mujoco_frame", "draw_frames_beside", "draw_transfer_gap"]


def mujoco_frame(pose, geometry_config: GeometryConfig | None = None) -> np.ndarray:
    """The station camera's MuJoCo frame (H, W, 3) of the mower settled at `pose` (m, m, rad)."""
    scene = build_model(geometry_config)
    camera = StationCamera(scene)
    try:
        return camera.rgb(MujocoMower(pose, scene).data)
    finally:
        camera.close()


def draw_frames_beside(pose, path: str | Path | None = None, seed: int = 0):
    """Sim style, field style and MuJoCo frames of the same pose side by side (Fig. 2 style),
    with the projected marker boxes drawn on each. Returns the `Figure` (written to `path` if
    given)."""
    from matplotlib.patches import Rectangle

    from mowerlib.report import new_figure, save_figure
    from mowerlib.sim.field import FieldRenderer, FieldStyleConfig
    from mowerlib.sim.render import SimRenderer

    geometry = Geometry()
    pose = np.asarray(pose, dtype=float)
    sim = SimRenderer(geometry).render(*pose)
    field_style = FieldStyleConfig(n_textures=1, occlusion_probability=0.0)
    field = FieldRenderer(geometry.config, field_style, seed=seed)
    frames = {
        "kinematic sim, sim style": sim,
        "kinematic sim, field style": field.render(pose, np.random.default_rng(seed)).image,
        "MuJoCo (physics + OpenGL)": mujoco_frame(pose),
    }
    boxes = (geometry.marker_boxes(pose)[0] + 1) * np.array([160, 90, 160, 90])
    fig = new_figure((13, 2.9), layout="tight")
    axes = fig.subplots(1, 3)
    for ax, (title, image) in zip(axes, frames.items(), strict=True):
        ax.imshow(image)
        for (x0, y0, x1, y1), colour in zip(boxes, ("cyan", "magenta"), strict=True):
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec=colour, lw=0.8))
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.suptitle(f"the same pose X = {pose[0]:.2f} m, Y = {pose[1]:.2f} m, "
                 f"θ = {np.degrees(pose[2]):.0f}°; boxes: the projection", fontsize=9)  # fmt: skip
    return save_figure(fig, path, 130)


def draw_transfer_gap(metrics: Mapping[str, Mapping], path: str | Path | None = None):
    """mAP@0.5 and median center error per marker of each detector on the MuJoCo test set
    (`metrics`: label → `evaluate_detector` result). Returns the `Figure` (written to `path`
    if given)."""
    from mowerlib.report import new_figure, save_figure

    names = ("stop_button", "logo")
    fig = new_figure((9, 3.2), layout="tight")
    ax_map, ax_err = fig.subplots(1, 2)
    width = 0.8 / max(len(metrics), 1)
    for i, (label, m) in enumerate(metrics.items()):
        x = np.arange(len(names)) + i * width
        ax_map.bar(x, [m["per_class"][n]["map50"] for n in names], width, label=label)
        errs = [m["per_class"][n]["center_error_px"]["median"] for n in names]
        ax_err.bar(x, [np.nan if e is None else e for e in errs], width, label=label)
    for ax, title in ((ax_map, "mAP@0.5"), (ax_err, "median center error (px at 320×180)")):
        ax.set_xticks(np.arange(len(names)) + width * (len(metrics) - 1) / 2, names)
        ax.set_title(title, fontsize=9)
    ax_map.set_ylim(0, 1.05)
    ax_err.set_ylim(0, None)
    ax_map.legend(fontsize=8, loc="lower left")
    fig.suptitle("detectors on MuJoCo test images (an unseen seed)", fontsize=9)
    return save_figure(fig, path, 130)
