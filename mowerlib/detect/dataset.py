"""Labelled marker datasets, rendered from the simulator and labelled from the exact geometry.

`make_dataset(style, n, out, seed)` is what `mowerlib dataset` runs. Poses cover the whole task
envelope: the start region, the approach, the target, off-axis and turned, with some frames
where a marker is out of view or occluded (labelled absent). Each split draws from its own
child of the seed, so the test split shares no random stream with training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mowerlib.detect.labels import SPLITS, split_counts, write_data_yaml, write_label_file
from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.progress import progress as progress_bar
from mowerlib.sim.field import FieldRenderer, FieldStyleConfig
from mowerlib.sim.render import SimRenderer

__all__ = [
    "DatasetConfig",
    "STYLES",
    "sample_poses",
    "render_labelled",
    "make_dataset",
    "ensure_dataset",
    "generator_fingerprint",
    "FieldPhotos",
    "make_field_photos",
]

STYLES = ("sim", "field")


@dataclass(frozen=True)
class DatasetConfig:
    """Pose coverage and split sizes of a generated dataset."""

    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train, val, test
    wide_x_m: tuple[float, float] = (-0.6, 0.6)  # the wide part of the pose mixture
    wide_y_m: tuple[float, float] = (-0.45, 1.05)
    wide_theta_deg: tuple[float, float] = (-65.0, 65.0)
    near_target_fraction: float = 0.3  # poses near the docking pose (the precision that counts)
    start_region_fraction: float = 0.25  # poses from the paper's start distribution
    sim_occlusion_probability: float = 0.1  # sim style: a white blob hides one marker


def sample_poses(n: int, rng: np.random.Generator, config: DatasetConfig) -> np.ndarray:
    """n poses (X m, Y m, θ rad) from a mixture over the task envelope."""
    kind = rng.random(n)
    near = kind < config.near_target_fraction
    start = ~near & (kind < config.near_target_fraction + config.start_region_fraction)
    wide = ~near & ~start
    poses = np.empty((n, 3))
    poses[wide] = rng.uniform(
        [config.wide_x_m[0], config.wide_y_m[0], math.radians(config.wide_theta_deg[0])],
        [config.wide_x_m[1], config.wide_y_m[1], math.radians(config.wide_theta_deg[1])],
        size=(int(wide.sum()), 3),
    )
    poses[near] = rng.uniform(
        [-0.08, 0.75, math.radians(-15)], [0.08, 1.04, math.radians(15)], size=(int(near.sum()), 3)
    )
    poses[start] = rng.uniform(
        [-0.2, -0.2, math.radians(-30)], [0.2, 0.2, math.radians(30)], size=(int(start.sum()), 3)
    )
    return poses


def _visible_boxes(geometry: Geometry, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact boxes (2, 4) in pixels, clipped to the image; absent if under half is inside."""
    cfg = geometry.config
    size = np.array([cfg.image_width, cfg.image_height], dtype=float)
    normalized = geometry.marker_boxes(pose)[0]  # (2, 4)
    boxes = np.full((2, 4), np.nan)
    present = np.zeros(2, bool)
    for m in range(2):
        lo = (normalized[m, :2] + 1) * size / 2
        hi = (normalized[m, 2:] + 1) * size / 2
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            continue
        clo, chi = np.clip(lo, 0, size), np.clip(hi, 0, size)
        full = np.prod(hi - lo)
        if full > 0 and np.prod(np.maximum(chi - clo, 0)) / full >= 0.5:
            boxes[m] = [clo[0], clo[1], chi[0], chi[1]]
            present[m] = True
    return boxes, present


def render_labelled(
    style: str,
    poses: np.ndarray,
    rng: np.random.Generator,
    geometry_config: GeometryConfig | None = None,
    config: DatasetConfig | None = None,
    field_renderer: FieldRenderer | None = None,
):
    """Yield (image (H, W, 3) uint8 RGB, boxes (2, 4) px, present (2,)) for each pose."""
    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    config = config or DatasetConfig()
    geometry_config = geometry_config or GeometryConfig()
    if style == "field":
        renderer = field_renderer or FieldRenderer(geometry_config, FieldStyleConfig(), rng)
        for pose in poses:
            frame = renderer.render(pose, rng)
            yield frame.image, frame.boxes_px, frame.present
        return
    geometry = Geometry(geometry_config)
    sim = SimRenderer(geometry)
    for pose in poses:
        image = sim.render(*pose)
        boxes, present = _visible_boxes(geometry, pose)
        if present.any() and rng.random() < config.sim_occlusion_probability:
            m = int(rng.choice(np.flatnonzero(present)))
            x0, y0, x1, y1 = boxes[m]
            cx, cy, r = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0) * 0.75 + 2
            cv2.ellipse(image, (int(cx * 16), int(cy * 16)), (int(r * 16), int(r * 16 * 0.8)),
                        0, 0, 360, (255, 255, 255), -1, cv2.LINE_AA, 4)  # fmt: skip
            boxes[m] = np.nan
            present[m] = False
        yield image, boxes, present


def make_dataset(
    style: str,
    n: int,
    out: str | Path,
    seed: int,
    config: DatasetConfig | None = None,
    geometry_config: GeometryConfig | None = None,
    progress: bool = True,
    light: str = "whole-day",
) -> dict[str, int]:
    """Render and label n images into a YOLO-layout dataset at `out`; returns split sizes.
    Field-style frames are lit at the sun elevations `light` names (`mowerlib.sim.daylight`:
    "whole-day", the default, "daytime" or "dusk")."""
    from mowerlib.sim.daylight import LIGHTS

    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    if light not in LIGHTS:
        raise ValueError(f"light must be one of {sorted(LIGHTS)}, got {light!r}")
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive integer number of images, got {n!r}")
    config = config or DatasetConfig()
    geometry_config = geometry_config or GeometryConfig()
    out = Path(out)
    counts = split_counts(n, config.split_fractions)
    size = (geometry_config.image_width, geometry_config.image_height)
    suffix = ".png" if style == "sim" else ".jpg"
    children = np.random.SeedSequence(seed).spawn(len(SPLITS) + 1)
    field = None
    if style == "field":  # one texture bank for all splits, from its own stream
        field = FieldRenderer(geometry_config, FieldStyleConfig(daylight=LIGHTS[light]),
                              np.random.default_rng(children[-1]))  # fmt: skip
    sizes = {}
    bar = progress_bar(total=n, desc=f"{style} dataset", disable=not progress)
    for split, count, child in zip(SPLITS, counts, children, strict=False):
        rng = np.random.default_rng(child)
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        poses = sample_poses(int(count), rng, config)
        np.savetxt(out / f"poses_{split}.csv", np.column_stack([poses[:, :2],
                   np.degrees(poses[:, 2])]), delimiter=",", header="x_m,y_m,theta_deg",
                   comments="", fmt="%.9f")  # fmt: skip
        frames = render_labelled(style, poses, rng, geometry_config, config, field)
        for i, (image, boxes, present) in enumerate(frames):
            name = f"{split}_{i:06d}"
            bgr = image[..., ::-1]
            params = [cv2.IMWRITE_JPEG_QUALITY, 95] if suffix == ".jpg" else []
            cv2.imwrite(str(out / "images" / split / f"{name}{suffix}"), bgr, params)
            write_label_file(out / "labels" / split / f"{name}.txt", boxes, present, size)
            bar.update(1)
        sizes[split] = int(count)
    bar.close()
    fingerprint = generator_fingerprint(config, geometry_config, FieldStyleConfig(
        daylight=LIGHTS[light]))  # fmt: skip
    write_data_yaml(out, {"style": style, "seed": seed, "n": n, "light": light,
                          "generator": fingerprint})  # fmt: skip
    return sizes


@dataclass
class FieldPhotos:
    """Field-style "photos" at the camera's resolution and their true boxes (photo pixels)."""

    paths: list[Path]
    boxes_px: np.ndarray  # (N, 2, 4)
    present: np.ndarray  # (N, 2)
    size: tuple[int, int]  # (W, H)


def make_field_photos(
    n: int,
    out: str | Path,
    seed: int,
    size: tuple[int, int] = (1280, 720),
    style: FieldStyleConfig | None = None,
    config: DatasetConfig | None = None,
) -> FieldPhotos:
    """n field-style frames rendered at `size` (the C270's 1280×720 by default), written as
    JPEG photos `out/photo_NNNN.jpg` with the truth in `out/truth.npz` — unlabelled photos
    for the pre-labelling tools, whose true boxes say how good the proposals are. Reused when
    `out` already holds the same n, seed and size."""
    out = Path(out)
    truth = out / "truth.npz"
    key = np.array([n, seed, *size])
    if truth.exists():
        saved = np.load(truth)
        if np.array_equal(saved["key"], key):
            paths = [out / f"photo_{i:04d}.jpg" for i in range(n)]
            if all(p.exists() for p in paths):
                return FieldPhotos(paths, saved["boxes_px"], saved["present"], tuple(size))
    geometry_config = GeometryConfig(image_width=size[0], image_height=size[1])
    bank, scenes = np.random.SeedSequence(seed).spawn(2)
    renderer = FieldRenderer(
        geometry_config, style or FieldStyleConfig(), np.random.default_rng(bank)
    )
    rng = np.random.default_rng(scenes)
    poses = sample_poses(n, rng, config or DatasetConfig())
    out.mkdir(parents=True, exist_ok=True)
    paths, boxes, present = [], np.empty((n, 2, 4)), np.empty((n, 2), bool)
    for i, pose in enumerate(poses):
        frame = renderer.render(pose, rng)  # already JPEG-compressed by the renderer
        paths.append(out / f"photo_{i:04d}.jpg")
        cv2.imwrite(str(paths[-1]), frame.image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
        boxes[i], present[i] = frame.boxes_px, frame.present
    np.savez(truth, key=key, boxes_px=boxes, present=present, poses=poses)
    return FieldPhotos(paths, boxes, present, tuple(size))


def generator_fingerprint(
    config: DatasetConfig | None = None, geometry_config: GeometryConfig | None = None,
    style: FieldStyleConfig | None = None,
) -> str:
    """A short hash of everything that shapes a generated dataset, so a stale one is remade."""
    import hashlib

    text = repr((config or DatasetConfig(), geometry_config or GeometryConfig(),
                 style or FieldStyleConfig()))  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def ensure_dataset(style: str, n: int, out: str | Path, seed: int, progress: bool = True) -> bool:
    """Make the dataset unless `out` already holds one of the same style, size and seed.

    Returns True when it was (re)made. Generation is deterministic, so reuse is exact.
    """
    from mowerlib.detect.labels import read_data_yaml

    out = Path(out)
    if (out / "data.yaml").exists():
        meta = read_data_yaml(out)
        same = (meta.get("style"), meta.get("n"), meta.get("seed")) == (style, n, seed)
        if same and meta.get("generator") == generator_fingerprint():
            return False
    make_dataset(style, n, out, seed, progress=progress)
    return True
