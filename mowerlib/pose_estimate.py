"""The inverse of the projection: the mower's pose from the four readings, by least squares."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mowerlib.geometry import Geometry

__all__ = ["estimate_pose"]


def estimate_pose(
    geometry: Geometry, readings: np.ndarray, iterations: int = 8, tol: float = 1e-12
) -> np.ndarray:
    """Least-squares pose (X m, Y m, θ rad) from readings (u1, v1, u2, v2), shape (N, 3).

    Starts from the intersection of each marker's viewing ray with the top-surface plane
    (exact for a point marker), then refines by Gauss–Newton over the bounding-box-center
    model, so noise-free readings are recovered to numerical precision and noisy ones in
    the least-squares sense. Rows with non-finite readings give NaN.
    """
    z = np.atleast_2d(np.asarray(readings, dtype=float))
    if z.shape[-1] != 4:
        raise ValueError(
            f"readings must have 4 numbers (u1, v1, u2, v2) per row, got shape {z.shape}"
        )
    finite = np.isfinite(z).all(axis=1)
    zf = np.where(finite[:, None], z, geometry.target_readings)
    pose = _pose_from_rays(geometry, zf)
    eps = np.array([1e-6, 1e-6, 1e-6])
    for _ in range(iterations):
        pred = geometry.marker_centers(pose)  # (N, 4)
        resid = zf - pred
        jac = np.empty((len(pose), 4, 3))
        for k in range(3):
            dp = pose.copy()
            dp[:, k] += eps[k]
            jac[:, :, k] = (geometry.marker_centers(dp) - pred) / eps[k]
        # normal equations per row: (JᵀJ) δ = Jᵀ r
        jt = np.transpose(jac, (0, 2, 1))  # (N, 3, 4)
        delta = np.linalg.solve(jt @ jac, (jt @ resid[:, :, None]))[:, :, 0]  # (N, 3)
        pose = pose + delta
        if np.max(np.abs(delta)) < tol:
            break
    pose[~finite] = np.nan
    return pose


def _pose_from_rays(geometry: Geometry, z: np.ndarray) -> np.ndarray:
    """Ray–plane intersection of both marker centers, then (X, Y, θ) from the two points."""
    r = geometry.camera.rotation
    p = geometry.camera.position
    h = geometry.config.mower_top_height_m
    points = []
    for m in range(2):
        u, v = z[:, 2 * m], z[:, 2 * m + 1]
        d_cam = np.stack(
            [u * geometry.camera.tan_half_w, v * geometry.camera.tan_half_h, np.ones_like(u)],
            axis=1,
        )  # (N, 3) ray direction in camera frame
        d_world = d_cam @ r  # rows of r are camera axes in world: world = Rᵀ·cam
        t = (h - p[2]) / np.where(np.abs(d_world[:, 2]) < 1e-9, -1e-9, d_world[:, 2])
        points.append(p[:2] + t[:, None] * d_world[:, :2])  # (N, 2)
    front, rear = points
    heading = front - rear  # along (−sin θ, cos θ)
    theta = np.arctan2(-heading[:, 0], heading[:, 1])
    f2 = geometry.marker_forward[1]
    x = rear[:, 0] + np.sin(theta) * f2
    y = rear[:, 1] - np.cos(theta) * f2
    return np.stack([x, y, theta], axis=1)
