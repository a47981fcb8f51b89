"""Top-down view of the docking scene (the left half of the paper's Fig. 2), in matplotlib."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mowerlib.geometry import Geometry
from mowerlib.sim.render import MARKER_COLORS_RGB

__all__ = ["draw_top_down", "mower_outline"]


def mower_outline(geometry: Geometry, pose: Sequence[float]) -> np.ndarray:
    """The mower body's rectangle in world (X, Y), shape (5, 2) closed, for pose (m, m, rad)."""
    cfg = geometry.config
    rear, front = -cfg.mower_rear_overhang_m, cfg.mower_length_m - cfg.mower_rear_overhang_m
    half = cfg.mower_width_m / 2
    local = np.array([[front, half], [front, -half], [rear, -half], [rear, half], [front, half]])
    return _to_world(pose, local)


def _to_world(pose: Sequence[float], local: np.ndarray) -> np.ndarray:
    """(forward, left) offsets in the mower frame → world (X, Y)."""
    x, y, th = pose
    s, c = math.sin(th), math.cos(th)
    fwd, left = local[:, 0], local[:, 1]
    return np.stack([x - s * fwd - c * left, y + c * fwd - s * left], axis=1)


def draw_top_down(
    ax,
    geometry: Geometry,
    pose: Sequence[float],
    trajectory: Sequence[Sequence[float]] | None = None,
    title: str | None = None,
) -> None:
    """Draw the station, camera, target pose, the mower at `pose` and its trajectory on `ax`."""
    from matplotlib.patches import Polygon, Rectangle

    cfg = geometry.config
    target = geometry.target_pose
    # charging station: a pad just ahead of the docked mower's front
    front = cfg.mower_length_m - cfg.mower_rear_overhang_m
    ax.add_patch(
        Rectangle((-0.35, target[1] + front), 0.7, 0.12, color="0.55", label="charging station")
    )
    ax.plot(cfg.camera_x_m, cfg.camera_y_m, marker="v", color="tab:blue", ms=10, ls="none",
            label="camera")  # fmt: skip
    ax.plot(*mower_outline(geometry, target).T, ls="--", color="tab:red", lw=1)
    ax.plot(target[0], target[1], marker="x", color="tab:red", ms=10, mew=2, ls="none",
            label="target (rear axle)")  # fmt: skip
    if trajectory is not None and len(trajectory) > 1:
        traj = np.asarray(trajectory)
        ax.plot(traj[:, 0], traj[:, 1], color="tab:green", lw=1.5, label="trajectory")
    ax.add_patch(Polygon(mower_outline(geometry, pose)[:-1], closed=True, fc="#3a7d2c", ec="k",
                         alpha=0.85, label="mower"))  # fmt: skip
    for m in range(2):
        local = np.stack([geometry.corner_forward[m], geometry.corner_left[m]], axis=1)
        color = np.array(MARKER_COLORS_RGB[m]) / 255
        ax.add_patch(Polygon(_to_world(pose, local), closed=True, fc=color, ec="none"))
    ax.plot(pose[0], pose[1], marker="o", color="k", ms=3)
    ax.set_aspect("equal")
    ax.set_xlim(-0.9, 0.9)
    ax.set_ylim(-0.6, cfg.camera_y_m + 0.2)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    if title:
        ax.set_title(title)
