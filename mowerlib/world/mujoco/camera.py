"""The station camera: MuJoCo frames (RGB) and labels from its segmentation rendering.

Rendering is MuJoCo's own OpenGL renderer (`mujoco.Renderer`); headless it runs on EGL with
Mesa's software rasteriser (`MUJOCO_GL=egl`, set here when nothing else chose a backend).
A label is the bounding box of the pixels the segmentation render gives a marker's geom,
so occlusion is included: a marker hidden behind something has fewer (or no) pixels. The
segmentation renders at `LABEL_SUPERSAMPLE`× the image's resolution and the box is scaled
back, so a label is the marker's extent to half a pixel: at 1× a thin, turned marker's
sharp corners cover no pixel center and its box shrinks by up to 2 px on one side.
"""

from __future__ import annotations

import numpy as np

from mowerlib.reality import add_image_noise
from mowerlib.world.mujoco.model import (
    CAMERA_NAME,
    LABEL_SUPERSAMPLE,
    MowerModel,
    import_mujoco,
)

__all__ = ["StationCamera", "MujocoCamera", "segmentation_boxes"]

MIN_MARKER_PIXELS = 2  # fewer segmentation pixels than this: the marker is absent
_GEOM = 5  # mjtObj.mjOBJ_GEOM


def segmentation_boxes(
    seg: np.ndarray, marker_geoms, scale: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes (2, 4) px (x0, y0, x1, y1; pixel i spans [i, i + 1)) and presence (2,)
    of each marker's pixels in a segmentation render (H, W, 2) of (object id, object type),
    rendered at `scale`× the image's resolution (boxes in image pixels)."""
    boxes, present, _ = _segmentation_boxes_counts(seg, marker_geoms, scale)
    return boxes, present


def _segmentation_boxes_counts(seg: np.ndarray, marker_geoms, scale: int):
    boxes = np.full((2, 4), np.nan)
    present = np.zeros(2, bool)
    counts = np.zeros(2)  # pixels of each marker, in image pixels
    geom = seg[..., 1] == _GEOM
    for m, gid in enumerate(marker_geoms):
        ys, xs = np.nonzero(geom & (seg[..., 0] == gid))
        counts[m] = len(xs) / scale**2
        if len(xs) >= MIN_MARKER_PIXELS * scale * scale:
            boxes[m] = np.array((xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)) / scale
            present[m] = True
    return boxes, present, counts


class StationCamera:
    """Renders a scene's station camera at its configured resolution (one GL context)."""

    def __init__(self, scene: MowerModel) -> None:
        mujoco = import_mujoco()
        self.scene = scene
        g = scene.geometry
        self.renderer = mujoco.Renderer(scene.model, g.image_height, g.image_width)
        self._labeller = None  # the supersampled segmentation renderer, made on first use
        self.last_pixel_counts = np.zeros(2)  # each marker's pixels in the last `labels`

    def rgb(self, data) -> np.ndarray:
        """The frame (H, W, 3) uint8 RGB of `data`'s state."""
        self.renderer.update_scene(data, camera=CAMERA_NAME)
        return self.renderer.render().copy()

    def labels(self, data) -> tuple[np.ndarray, np.ndarray]:
        """Marker boxes (2, 4) px and presence (2,) from the segmentation render."""
        if self._labeller is None:
            g, k = self.scene.geometry, LABEL_SUPERSAMPLE
            self._labeller = import_mujoco().Renderer(self.scene.model, g.image_height * k,
                                                      g.image_width * k)  # fmt: skip
            self._labeller.enable_segmentation_rendering()
        self._labeller.update_scene(data, camera=CAMERA_NAME)
        seg = self._labeller.render()
        boxes, present, self.last_pixel_counts = _segmentation_boxes_counts(
            seg, self.scene.marker_geoms, LABEL_SUPERSAMPLE
        )
        return boxes, present

    def close(self) -> None:
        self.renderer.close()
        if self._labeller is not None:
            self._labeller.close()


class MujocoCamera:
    """The control loop's sensor in the MuJoCo world: the frame of the plant's own state
    (`observe(pose)` ignores `pose`, which is the plant's; the physics is the truth), with
    optional sensor noise of `image_noise_sigma` grey levels, seeded."""

    def __init__(self, camera: StationCamera, mower, image_noise_sigma: float = 0.0,
                 seed: int = 0) -> None:  # fmt: skip
        self.camera = camera
        self.mower = mower
        self.noise = image_noise_sigma
        self.rng = np.random.default_rng([seed, 3])

    def observe(self, pose=None) -> dict[str, np.ndarray]:
        return {"frame": self.capture()}

    def capture(self) -> np.ndarray:
        image = self.camera.rgb(self.mower.data)
        if self.noise > 0:
            image = add_image_noise(image, self.noise, self.rng)
        return image
