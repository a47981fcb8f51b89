"""Camera calibration from the mower itself: where the installed camera really is.

A user places the mower at a few poses marked on the ground (the target, 0.5 m short of it,
0.2 m to either side, the start line) and records a few frames at each; the detector's
readings there, against what `Geometry` projects for each candidate camera, give the
camera's lateral offset, height, pitch, yaw, roll and field of view by least squares
(`scipy.optimize.least_squares`, residuals in pixels, the median reading per pose so a
missed or wild detection does not pull). The camera's distance along the axis
(`camera_y_m`) is measured with a tape and stays as configured.

The result is a camera file (JSON): the calibrated `GeometryConfig` fields, the residuals
per pose, the frames used. The control loop estimates the pose with the calibrated camera
and gives the policy the readings its training camera would have seen at that pose
(re-projection), so one trained agent serves any installation inside `ENVELOPE`; a camera
outside it is refused with the field and the limit.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mowerlib.geometry import Geometry, GeometryConfig

__all__ = ["CALIBRATED_FIELDS", "MARKED_POSES", "ENVELOPE", "CameraCalibration",
           "calibrate_camera", "load_camera_file", "check_envelope", "apply_install"]  # fmt: skip

CALIBRATED_FIELDS = ("camera_x_m", "camera_height_m", "camera_pitch_deg", "camera_yaw_deg",
                     "camera_roll_deg", "diagonal_fov_deg")  # fmt: skip
MARKED_POSES = ((0.0, 1.0, 0.0), (0.0, 0.5, 0.0), (0.2, 0.5, 0.0), (-0.2, 0.5, 0.0),
                (0.0, 0.0, 0.0))  # fmt: skip
"""X m, Y m, θ deg: the target, 0.5 m short of it, 0.2 m to either side, the start line."""

ENVELOPE = {"camera_x_m": 0.05, "camera_height_m": 0.15, "camera_pitch_deg": 5.0,
            "camera_yaw_deg": 3.0, "camera_roll_deg": 3.0, "diagonal_fov_deg": 15.0}  # fmt: skip
"""How far (±) from the training camera a calibrated one may be for the trained agent to
serve it by re-projection: the markers stay in view over the task and the pose estimate
stays well conditioned."""

FORMAT = 1


@dataclasses.dataclass(frozen=True)
class CameraCalibration:
    camera: GeometryConfig  # the nominal config with the calibrated fields
    residual_px: dict[str, float]  # rms and max over all poses' four readings
    per_pose_px: list[float]  # rms per marked pose
    frames: list[int]  # frames used per pose (after dropping misses)
    poses_deg: list[tuple[float, float, float]]

    def fields(self) -> dict[str, float]:
        return {f: float(getattr(self.camera, f)) for f in CALIBRATED_FIELDS}

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        data = {"format": FORMAT, "camera": self.fields(), "residual_px": self.residual_px,
                "per_pose_px": self.per_pose_px, "frames": self.frames,
                "poses_deg": [list(p) for p in self.poses_deg]}  # fmt: skip
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(path)
        return path


def _with(nominal: GeometryConfig, params: np.ndarray) -> GeometryConfig:
    return dataclasses.replace(nominal, **dict(zip(CALIBRATED_FIELDS, map(float, params),
                                                   strict=True)))  # fmt: skip


def calibrate_camera(readings_per_pose: Sequence[np.ndarray],
                     poses_deg: Sequence[tuple[float, float, float]] = MARKED_POSES,
                     nominal: GeometryConfig | None = None) -> CameraCalibration:
    """`readings_per_pose[k]`: the detector's readings (F, 4) with the mower at
    `poses_deg[k]` (NaN rows, missed detections, are dropped)."""
    from scipy.optimize import least_squares

    nominal = nominal or GeometryConfig()
    if len(readings_per_pose) != len(poses_deg):
        raise ValueError(f"{len(readings_per_pose)} sets of readings for {len(poses_deg)} poses")
    targets, frames = [], []
    for k, readings in enumerate(readings_per_pose):
        r = np.asarray(readings, dtype=float).reshape(-1, 4)
        r = r[np.isfinite(r).all(axis=1)]
        if len(r) == 0:
            raise ValueError(f"no complete reading at marked pose {k} {poses_deg[k]}: both "
                             "markers must be seen in at least one frame")  # fmt: skip
        targets.append(np.median(r, axis=0))
        frames.append(len(r))
    targets = np.array(targets)  # (K, 4)
    poses = np.array([(x, y, math.radians(t)) for x, y, t in poses_deg])
    scale = np.array([nominal.image_width, nominal.image_height] * 2) / 2  # normalized → px

    def residuals(params: np.ndarray) -> np.ndarray:
        predicted = Geometry(_with(nominal, params)).marker_centers(poses)
        return ((predicted - targets) * scale).ravel()

    start = np.array([getattr(nominal, f) for f in CALIBRATED_FIELDS], dtype=float)
    fit = least_squares(residuals, start, x_scale=[0.01, 0.01, 0.1, 0.1, 0.1, 0.5],
                        method="lm", xtol=1e-12, ftol=1e-12)  # fmt: skip
    r = residuals(fit.x).reshape(len(poses), 4)
    return CameraCalibration(
        _with(nominal, fit.x),
        {"rms": float(np.sqrt(np.mean(r**2))), "max": float(np.abs(r).max())},
        [float(np.sqrt(np.mean(row**2))) for row in r], frames,
        [tuple(map(float, p)) for p in poses_deg],
    )


def check_envelope(camera: GeometryConfig, training: GeometryConfig | None = None) -> None:
    """Raise ValueError naming every field outside `ENVELOPE` around the training camera."""
    training = training or GeometryConfig()
    outside = []
    for name, limit in ENVELOPE.items():
        delta = getattr(camera, name) - getattr(training, name)
        if abs(delta) > limit:
            outside.append(f"{name} {getattr(camera, name):.4g} (the agent's camera: "
                           f"{getattr(training, name):.4g}, at most ±{limit} away)")
    if outside:
        raise ValueError("the calibrated camera is outside the envelope the trained agent "
                         "serves: " + "; ".join(outside) + "; move the camera closer to the "
                         "training placement, or train for this one")  # fmt: skip


def load_camera_file(path: str | Path, nominal: GeometryConfig | None = None) -> GeometryConfig:
    """A camera file (from `mowerlib calibrate`) → the `GeometryConfig` the loop estimates
    with; checked against `ENVELOPE`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"camera file {path}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"camera file {path}: not a mowerlib camera file (format {FORMAT})")
    fields = data.get("camera", {})
    unknown = sorted(set(fields) - set(CALIBRATED_FIELDS))
    if unknown:
        raise ValueError(f"camera file {path}: unknown fields {unknown}")
    camera = dataclasses.replace(nominal or GeometryConfig(), **fields)
    check_envelope(camera, nominal)
    return camera


def apply_install(nominal: GeometryConfig, path: str | Path) -> GeometryConfig:
    """An installed camera given as `GeometryConfig` overrides in JSON (for trying
    calibration without hardware: `--render-install`, `evaluate --install`)."""
    path = Path(path)
    try:
        overrides = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"install file {path}: {exc}") from None
    known = {f.name for f in dataclasses.fields(GeometryConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"install file {path}: unknown GeometryConfig fields {unknown}")
    return dataclasses.replace(nominal, **overrides)


# ---------------------------------------------------------------------- `mowerlib calibrate`
def render_marked_frames(install: GeometryConfig, frames: int, style: str, seed: int,
                         image_noise_sigma: float = 2.0) -> list[list[np.ndarray]]:
    """Frames of the mower at each marked pose through an installed camera (rendered: for
    trying calibration without hardware). Each frame has its own noise seed."""
    from mowerlib.sim.sensors import RenderedCamera

    out = []
    for k, (x, y, t) in enumerate(MARKED_POSES):
        pose = (x, y, math.radians(t))
        out.append([RenderedCamera(style, install, seed=seed + 1000 * k + f,
                                   image_noise_sigma=image_noise_sigma).capture(pose)
                    for f in range(frames)])  # fmt: skip
    return out


def read_marked_frames(folder: str | Path, frames: int) -> list[list[np.ndarray]]:
    """Photos in `folder/0`, `folder/1`, ... (one subfolder per marked pose, in the order
    of `MARKED_POSES`), at most `frames` per pose, as RGB."""
    import cv2

    folder = Path(folder)
    out = []
    for k in range(len(MARKED_POSES)):
        sub = folder / str(k)
        files = sorted(p for p in sub.glob("*") if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
        if not files:
            raise ValueError(f"no photos in {sub} for marked pose {k} {MARKED_POSES[k]} "
                             f"(X m, Y m, θ deg)")  # fmt: skip
        out.append([cv2.imread(str(p))[..., ::-1] for p in files[:frames]])
    return out


def add_calibrate_arguments(parser) -> None:
    parser.add_argument("--out", required=True, help="the camera file to write (JSON)")
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", help="folder with a subfolder of photos per marked pose "
                     f"(0..{len(MARKED_POSES) - 1}: {MARKED_POSES}, X m, Y m, θ deg)")
    src.add_argument("--render-install", help="render the marked poses through an installed "
                     "camera given as GeometryConfig overrides in JSON (no hardware)")
    parser.add_argument("--detector", default="results/detector-field.pt",
                        help="detector weights, or 'color' for sim-style frames")
    parser.add_argument("--style", choices=["sim", "field"], default="field",
                        help="with --render-install: the image style")
    parser.add_argument("--frames", type=int, default=20, help="frames per marked pose")
    parser.add_argument("--seed", type=int, default=0)  # fmt: skip


def main_calibrate(args) -> int:
    nominal = GeometryConfig()
    if args.frames < 1:
        raise ValueError(f"--frames must be ≥ 1, got {args.frames}")
    if args.render_install:
        install = apply_install(nominal, args.render_install)
        frames = render_marked_frames(install, args.frames, args.style, args.seed)
    else:
        frames = read_marked_frames(args.images, args.frames)
    if args.detector == "color":
        from mowerlib.sim import ColorMarkerReader

        reader = ColorMarkerReader()
    else:
        from mowerlib.detect.infer import MarkerDetector

        reader = MarkerDetector.load(args.detector)
    readings = [np.array([reader(f) for f in pose_frames]) for pose_frames in frames]
    cal = calibrate_camera(readings, MARKED_POSES, nominal)
    cal.save(args.out)
    print(f"calibrated from {sum(cal.frames)} frames at {len(MARKED_POSES)} marked poses: "
          f"residual rms {cal.residual_px['rms']:.2f} px, max {cal.residual_px['max']:.2f} px")
    for name, value in cal.fields().items():
        print(f"  {name:18s} {value:9.4f}   (nominal {getattr(nominal, name):.4f})")
    try:
        check_envelope(cal.camera, nominal)
    except ValueError as exc:
        print(f"warning: {exc}")
        return 1
    print(f"wrote {args.out}")
    return 0
