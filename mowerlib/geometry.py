"""Camera, mower and marker geometry: projection of the two markers and the inverse pose estimate.

Frame (see DESIGN.md): X lateral, Y toward the charging station, Z up, metres. The mower's
pose (X, Y, θ) is its rear-axle position and its heading measured from +Y, positive
counter-clockwise, so the heading vector is (−sin θ, cos θ) and the mower's left is
(−cos θ, −sin θ). The camera sits at the station and looks toward −Y, pitched down.

Image coordinates are normalized to (−1, 1): u = 2·cx/W − 1, v = 2·cy/H − 1, where (cx, cy)
is the center of a marker's axis-aligned bounding box in continuous pixel coordinates (the
image spans [0, W] × [0, H]; pixel i covers [i, i + 1)). u grows to the right of the image,
v downward. Because the normalization is linear, bounding-box centers are computed directly
in normalized coordinates, independent of the rendered resolution.

Marker 1 is the stop button (front), marker 2 the logo (rear); class ids 0 and 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["GeometryConfig", "Geometry", "MARKER_NAMES", "IMAGE_SIZE", "STOP_LINE_Y_M"]

MARKER_NAMES = ("stop_button", "logo")
IMAGE_SIZE = (320, 180)  # px (W, H): the camera image rendered, labelled and detected
STOP_LINE_Y_M = 1.0  # m, the docking line and target Y (the paper: X = 0, Y = 1 m, θ = 0)


@dataclass(frozen=True)
class GeometryConfig:
    """Every length of the camera, the mower and its markers, in one place.

    Angles a person types are in degrees here; `Geometry` converts them once.
    Defaults are DESIGN.md's (the paper gives none).
    """

    # camera: Logitech C270-like, 55° diagonal field of view on a 16:9 sensor
    image_width: int = IMAGE_SIZE[0]  # px, rendered resolution (the 1280×720 sensor's aspect)
    image_height: int = IMAGE_SIZE[1]  # px
    diagonal_fov_deg: float = 55.0  # deg
    camera_x_m: float = 0.0  # m, on the station's axis
    camera_y_m: float = 2.4  # m
    camera_height_m: float = 0.8  # m above ground
    camera_pitch_deg: float = 20.0  # deg down from horizontal
    camera_yaw_deg: float = 0.0  # deg, counter-clockwise about +Z (0: looking toward −Y)
    camera_roll_deg: float = 0.0  # deg, about the optical axis

    # mower body (for drawing and the field-style renderer)
    mower_length_m: float = 0.78  # m
    mower_width_m: float = 0.54  # m
    mower_rear_overhang_m: float = 0.15  # m behind the rear axle
    mower_top_height_m: float = 0.30  # m, height of the top surface carrying the markers

    # markers on the top surface: forward offset from the rear axle, size (lateral, longitudinal)
    marker1_forward_m: float = 0.45  # m, stop button
    marker1_width_m: float = 0.06  # m, lateral extent
    marker1_length_m: float = 0.06  # m, longitudinal extent
    marker2_forward_m: float = 0.10  # m, logo
    marker2_width_m: float = 0.12  # m
    marker2_length_m: float = 0.06  # m

    # the docking target (paper: X = 0, Y = 1 m, θ = 0)
    target_x_m: float = 0.0
    target_y_m: float = STOP_LINE_Y_M
    target_theta_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("image_width", "image_height"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 8:
                raise ValueError(f"GeometryConfig.{name} must be an integer ≥ 8 px, got {value!r}")
        if not 1.0 < self.diagonal_fov_deg < 170.0:
            raise ValueError(
                f"GeometryConfig.diagonal_fov_deg must be in (1, 170) degrees, "
                f"got {self.diagonal_fov_deg!r}"
            )
        if self.camera_height_m <= self.mower_top_height_m:
            raise ValueError(
                f"camera_height_m ({self.camera_height_m} m) must be above the mower's top "
                f"surface ({self.mower_top_height_m} m)"
            )
        for name in ("marker1_width_m", "marker1_length_m", "marker2_width_m", "marker2_length_m"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"GeometryConfig.{name} must be > 0 m, got {getattr(self, name)!r}"
                )


@dataclass
class _Camera:
    """World→camera transform and the normalized-coordinate scales, precomputed."""

    position: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3) rows: camera x (image right), y (image down), z (optical axis)
    tan_half_w: float
    tan_half_h: float


def _camera_from_config(cfg: GeometryConfig) -> _Camera:
    diag = math.hypot(cfg.image_width, cfg.image_height)
    tan_half_diag = math.tan(math.radians(cfg.diagonal_fov_deg) / 2.0)
    tan_half_w = tan_half_diag * cfg.image_width / diag
    tan_half_h = tan_half_diag * cfg.image_height / diag

    pitch = math.radians(cfg.camera_pitch_deg)
    # camera looking toward −Y, level: right = −X, down = −Z, forward = −Y; then pitch down
    right = np.array([-1.0, 0.0, 0.0])
    down = np.array([0.0, math.sin(pitch), -math.cos(pitch)])
    forward = np.array([0.0, -math.cos(pitch), -math.sin(pitch)])
    roll = math.radians(cfg.camera_roll_deg)
    right, down = (
        math.cos(roll) * right + math.sin(roll) * down,
        -math.sin(roll) * right + math.cos(roll) * down,
    )
    yaw = math.radians(cfg.camera_yaw_deg)
    rz = np.array(
        [[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1.0]]
    )
    rotation = np.stack([rz @ right, rz @ down, rz @ forward])
    position = np.array([cfg.camera_x_m, cfg.camera_y_m, cfg.camera_height_m])
    return _Camera(position, rotation, tan_half_w, tan_half_h)


@dataclass
class Geometry:
    """Projection of the markers for a pose, and the pose estimate from the four readings.

    All batch methods take poses as an array of shape (N, 3) — (X m, Y m, θ rad) — or (3,).
    """

    config: GeometryConfig = field(default_factory=GeometryConfig)

    def __post_init__(self) -> None:
        cfg = self.config
        self.camera = _camera_from_config(cfg)
        # marker centers in the mower frame (forward m, left m) and half sizes
        self.marker_forward = np.array([cfg.marker1_forward_m, cfg.marker2_forward_m])
        self.marker_half_length = np.array([cfg.marker1_length_m, cfg.marker2_length_m]) / 2
        self.marker_half_width = np.array([cfg.marker1_width_m, cfg.marker2_width_m]) / 2
        # corner offsets (forward, left) of each marker, (2, 4): order front-left, front-right,
        # rear-right, rear-left so that the corners trace the quadrilateral
        sf = np.array([1.0, 1.0, -1.0, -1.0])
        sl = np.array([1.0, -1.0, -1.0, 1.0])
        self.corner_forward = self.marker_forward[:, None] + sf * self.marker_half_length[:, None]
        self.corner_left = sl * self.marker_half_width[:, None]
        self.target_pose = np.array(
            [cfg.target_x_m, cfg.target_y_m, math.radians(cfg.target_theta_deg)]
        )
        self._box_matrix_t = np.ascontiguousarray(self._make_box_matrix().T)  # (24, 5)
        self.target_readings = self.marker_centers(self.target_pose)[0]  # (4,)
        # v⁰: the target's two v readings, the reward's tracking reference (v1, v2)
        self.target_v = (float(self.target_readings[1]), float(self.target_readings[3]))
        self._scalar_constants()

    # ------------------------------------------------------------------ batch projection
    def marker_quads(self, poses: np.ndarray) -> np.ndarray:
        """Normalized image coordinates of each marker's corners, shape (N, 2, 4, 2) (u, v);
        +inf for a corner at or behind the camera."""
        poses = _as_poses(poses)
        cam = self._corners_camera_planar(poses[:, 0], poses[:, 1], poses[:, 2])  # (24, N)
        z = cam[16:]
        behind = z <= 1e-6
        uv = np.stack([cam[0:8] / z, cam[8:16] / z], axis=-1)  # (8, N, 2): (corner, marker)
        uv[behind] = np.inf
        return uv.reshape(4, 2, -1, 2).transpose(2, 1, 0, 3)

    def marker_boxes(self, poses: np.ndarray) -> np.ndarray:
        """Bounding boxes in normalized coordinates, shape (N, 2, 4): (u_min, v_min, u_max, v_max).

        Same numbers as the min/max over `marker_quads` (tested).
        """
        poses = _as_poses(poses)
        boxes = self.marker_boxes_planar(poses[:, 0], poses[:, 1], poses[:, 2])  # (4, 2, N)
        return boxes.transpose(2, 1, 0)

    def marker_boxes_planar(self, x: np.ndarray, y: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Bounding boxes with the batch axis last, shape (4, 2, N): (u_min, v_min, u_max,
        v_max) × marker × pose, for poses given as three (N,) arrays (m, m, rad).

        Every corner's camera coordinate is linear in (X, Y, sin θ, cos θ, 1), so one matrix
        product gives them all (the scale to normalized units folded in). The batch axis is
        kept last so that every elementwise op runs on contiguous rows: numpy is ~10× slower
        on short strided inner axes.
        """
        n = len(x)
        cam = self._corners_camera_planar(x, y, theta)  # (24, N): x, y, z blocks
        inv_z = 1.0 / cam[16:]  # (8, N)
        boxes = np.empty((4, 2, n))
        for i in range(2):  # u, then v
            q = cam[8 * i : 8 * i + 8] * inv_z  # (8, N): (corner, marker)
            c0, c1, c2, c3 = q[0:2], q[2:4], q[4:6], q[6:8]  # (2, N) per corner
            np.minimum(np.minimum(c0, c1), np.minimum(c2, c3), out=boxes[i])
            np.maximum(np.maximum(c0, c1), np.maximum(c2, c3), out=boxes[i + 2])
        z = cam[16:]
        zmin = np.minimum(np.minimum(z[0:2], z[2:4]), np.minimum(z[4:6], z[6:8]))  # (2, N)
        behind = zmin <= 1e-6  # a corner at or behind the camera
        if behind.any():
            boxes[:, behind] = np.inf
        return boxes

    def _corners_camera_planar(self, x: np.ndarray, y: np.ndarray, theta: np.ndarray):
        """Scaled camera coordinates of every corner, (24, N): x, y, z blocks of 8 rows
        (corner, marker), for poses given as three (N,) arrays."""
        features = np.empty((5, len(x)))
        features[0] = x
        features[1] = y
        np.sin(theta, out=features[2])
        np.cos(theta, out=features[3])
        features[4] = 1.0
        return self._box_matrix_t @ features

    def _make_box_matrix(self) -> np.ndarray:
        """(5, 24) map from (X, Y, sin θ, cos θ, 1) to the scaled camera coordinates of every
        corner, laid out (axis, corner, marker); see `marker_boxes_one` for the same algebra."""
        r, p = self.camera.rotation, self.camera.position
        dz = self.config.mower_top_height_m - p[2]
        scale = (1.0 / self.camera.tan_half_w, 1.0 / self.camera.tan_half_h, 1.0)
        m = np.zeros((5, 3, 4, 2))
        for k in range(3):
            for j in range(4):
                for mk in range(2):
                    a, b = self.corner_forward[mk, j], self.corner_left[mk, j]
                    col = np.array(
                        [
                            r[k, 0],  # X
                            r[k, 1],  # Y
                            -a * r[k, 0] - b * r[k, 1],  # sin θ
                            a * r[k, 1] - b * r[k, 0],  # cos θ
                            r[k, 2] * dz - r[k, 0] * p[0] - r[k, 1] * p[1],  # 1
                        ]
                    )
                    m[:, k, j, mk] = col * scale[k]
        return m.reshape(5, 24)

    def marker_centers(self, poses: np.ndarray) -> np.ndarray:
        """Bounding-box centers (u1, v1, u2, v2), shape (N, 4)."""
        boxes = self.marker_boxes(poses)
        centers = (boxes[..., :2] + boxes[..., 2:]) / 2  # (N, 2, 2)
        return centers.reshape(len(centers), 4)

    def markers_in_view(self, poses: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether both markers' bounding boxes lie inside the image, shape (N,) bool.

        `margin` is in normalized units (2/W per pixel horizontally).
        """
        boxes = self.marker_boxes(poses)
        inside = (boxes[..., 0] >= -1 + margin) & (boxes[..., 2] <= 1 - margin)
        inside &= (boxes[..., 1] >= -1 + margin) & (boxes[..., 3] <= 1 - margin)
        return inside.all(axis=1)

    def to_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Normalized (u, v) → continuous pixel coordinates (cx, cy) at the configured size."""
        uv = np.asarray(uv, dtype=float)
        scale = np.array([self.config.image_width, self.config.image_height]) / 2
        return (uv + 1.0) * scale

    # ------------------------------------------------------------------ scalar fast path
    def _scalar_constants(self) -> None:
        r = self.camera.rotation
        self._r = tuple(tuple(float(v) for v in row) for row in r)
        self._p = tuple(float(v) for v in self.camera.position)
        self._dz = self.config.mower_top_height_m - self._p[2]
        self._kw = 1.0 / self.camera.tan_half_w
        self._kh = 1.0 / self.camera.tan_half_h
        self._corners = tuple(
            tuple(
                (float(self.corner_forward[m, k]), float(self.corner_left[m, k])) for k in range(4)
            )
            for m in range(2)
        )

    def _corner_uv_one(self, x: float, y: float, theta: float, behind_ok: bool):
        """Pure-Python (us, vs) of each marker's four corners for one pose, per marker; a
        corner at or behind the camera is clamped to a depth of 1 µm with `behind_ok`, else
        the result is None."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._r
        px, py, _ = self._p
        dz = self._dz
        s, c = math.sin(theta), math.cos(theta)
        dx, dy = x - px, y - py
        ax = r00 * dx + r01 * dy + r02 * dz
        ay = r10 * dx + r11 * dy + r12 * dz
        az = r20 * dx + r21 * dy + r22 * dz
        fx, fy, fz = -r00 * s + r01 * c, -r10 * s + r11 * c, -r20 * s + r21 * c
        lx, ly, lz = -r00 * c - r01 * s, -r10 * c - r11 * s, -r20 * c - r21 * s
        kw, kh = self._kw, self._kh
        markers = []
        for corners in self._corners:
            us, vs = [], []
            for a, b in corners:
                zc = az + a * fz + b * lz
                if zc <= 1e-6:
                    if not behind_ok:
                        return None
                    zc = 1e-6
                us.append((ax + a * fx + b * lx) / zc * kw)
                vs.append((ay + a * fy + b * ly) / zc * kh)
            markers.append((us, vs))
        return markers

    def marker_boxes_one(self, x: float, y: float, theta: float) -> tuple[tuple[float, ...], ...]:
        """Pure-Python bounding boxes for one pose, laid out as `marker_boxes_planar`'s:
        ((u_min1, u_min2), (v_min1, v_min2), (u_max1, u_max2), (v_max1, v_max2)).

        Same numbers as `marker_boxes` (tested); used where numpy's per-call overhead dominates
        (the single env's step). Returns +inf coordinates when a marker is behind the camera.
        """
        markers = self._corner_uv_one(x, y, theta, behind_ok=False)
        if markers is None:
            return ((math.inf,) * 2,) * 4
        (us1, vs1), (us2, vs2) = markers
        return (
            (min(us1), min(us2)),
            (min(vs1), min(vs2)),
            (max(us1), max(us2)),
            (max(vs1), max(vs2)),
        )

    def marker_quads_one(self, x: float, y: float, theta: float) -> list[list[tuple[float, float]]]:
        """Pure-Python corner coordinates (u, v) of both markers for one pose (for rendering)."""
        markers = self._corner_uv_one(x, y, theta, behind_ok=True)
        return [list(zip(us, vs, strict=True)) for us, vs in markers]

    # ------------------------------------------------------------------ inverse
    def estimate_pose(
        self, readings: np.ndarray, iterations: int = 8, tol: float = 1e-12
    ) -> np.ndarray:
        """Least-squares pose (X m, Y m, θ rad) from readings (u1, v1, u2, v2), shape (N, 3).

        Starts from the intersection of each marker's viewing ray with the top-surface plane
        (exact for a point marker), then refines by Gauss–Newton over the bounding-box-center
        model, so noise-free readings are recovered to numerical precision and noisy ones in
        the least-squares sense. Rows with non-finite readings give NaN, and so do rows no
        pose explains (e.g. the front marker below the rear one; one in ten uniformly random
        readings), without a floating-point warning: NaN is the answer, not an accident.
        """
        z = np.atleast_2d(np.asarray(readings, dtype=float))
        if z.shape[-1] != 4:
            raise ValueError(
                f"readings must have 4 numbers (u1, v1, u2, v2) per row, got shape {z.shape}"
            )
        finite = np.isfinite(z).all(axis=1)
        zf = np.where(finite[:, None], z, self.target_readings)
        pose = self._pose_from_rays(zf)
        eps = np.array([1e-6, 1e-6, 1e-6])
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            pose = self._refine(zf, pose, eps, iterations, tol)
        pose[~(finite & np.isfinite(pose).all(axis=1))] = np.nan
        return pose

    def _refine(self, zf, pose, eps, iterations: int, tol: float) -> np.ndarray:
        for _ in range(iterations):  # Gauss–Newton from `pose` on finite readings `zf`
            pred = self.marker_centers(pose)  # (N, 4)
            resid = zf - pred
            jac = np.empty((len(pose), 4, 3))
            for k in range(3):
                dp = pose.copy()
                dp[:, k] += eps[k]
                jac[:, :, k] = (self.marker_centers(dp) - pred) / eps[k]
            # normal equations per row: (JᵀJ) δ = Jᵀ r
            jt = np.transpose(jac, (0, 2, 1))  # (N, 3, 4)
            delta = np.linalg.solve(jt @ jac, (jt @ resid[:, :, None]))[:, :, 0]  # (N, 3)
            pose = pose + delta
            if np.max(np.abs(delta)) < tol:
                break
        return pose

    def _pose_from_rays(self, z: np.ndarray) -> np.ndarray:
        """Ray–plane intersection of both marker centers, then (X, Y, θ) from the two points."""
        r = self.camera.rotation
        p = self.camera.position
        h = self.config.mower_top_height_m
        points = []
        for m in range(2):
            u, v = z[:, 2 * m], z[:, 2 * m + 1]
            d_cam = np.stack(
                [u * self.camera.tan_half_w, v * self.camera.tan_half_h, np.ones_like(u)],
                axis=1,
            )  # (N, 3) ray direction in camera frame
            d_world = d_cam @ r  # rows of r are camera axes in world: world = Rᵀ·cam
            t = (h - p[2]) / np.where(np.abs(d_world[:, 2]) < 1e-9, -1e-9, d_world[:, 2])
            points.append(p[:2] + t[:, None] * d_world[:, :2])  # (N, 2)
        front, rear = points
        heading = front - rear  # along (−sin θ, cos θ)
        theta = np.arctan2(-heading[:, 0], heading[:, 1])
        f2 = self.marker_forward[1]
        x = rear[:, 0] + np.sin(theta) * f2
        y = rear[:, 1] - np.cos(theta) * f2
        return np.stack([x, y, theta], axis=1)


def _as_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim == 1:
        poses = poses[None, :]
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3) as (X m, Y m, θ rad), got {poses.shape}")
    return poses
