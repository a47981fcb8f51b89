"""Sim-style camera images (the right half of the paper's Fig. 2) and a color reader for them.

Sim style: marker 1 (stop button) a red quadrilateral, marker 2 (logo) a black one, on a
white background. Polygons are filled anti-aliased at 1/16-pixel precision so that the
rendered boxes carry sub-pixel information.
"""

from __future__ import annotations

import cv2
import numpy as np

from mowerlib.geometry import Geometry

__all__ = ["SimRenderer", "ColorMarkerReader", "MARKER_COLORS_RGB"]

MARKER_COLORS_RGB = ((220, 20, 20), (0, 0, 0))  # marker 1 red, marker 2 black
BACKGROUND_RGB = (255, 255, 255)
_SHIFT = 4  # fixed-point bits for cv2 polygon coordinates (1/16 px)


class SimRenderer:
    """Renders the camera's view of the two markers for a pose, as RGB uint8 (H, W, 3)."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        cfg = geometry.config
        self.width, self.height = cfg.image_width, cfg.image_height
        self._background = np.full((self.height, self.width, 3), BACKGROUND_RGB, dtype=np.uint8)
        # normalized → fixed-point OpenCV pixel coordinates (OpenCV puts pixel centers at
        # integers, our continuous convention at i + 0.5)
        self._sx = self.width / 2 * (1 << _SHIFT)
        self._sy = self.height / 2 * (1 << _SHIFT)
        self._half = 0.5 * (1 << _SHIFT)

    def render(self, x: float, y: float, theta: float, out: np.ndarray | None = None) -> np.ndarray:
        """The camera image at pose (X m, Y m, θ rad); writes into `out` when given."""
        if out is None:
            image = self._background.copy()
        else:
            image = out
            image[...] = self._background
        quads = self.geometry.marker_quads_one(x, y, theta)
        sx, sy, half = self._sx, self._sy, self._half
        for quad, color in zip(quads, MARKER_COLORS_RGB, strict=True):
            pts = np.array(
                [[round((u + 1) * sx - half), round((v + 1) * sy - half)] for u, v in quad],
                dtype=np.int32,
            )
            cv2.fillPoly(image, [pts], color, lineType=cv2.LINE_AA, shift=_SHIFT)
        return image


class ColorMarkerReader:
    """Image → readings (u1, v1, u2, v2) for sim-style images, by color thresholds.

    A classical reader: the bounding box of the "red" pixels is marker 1 and that of the
    "dark" pixels marker 2. A marker with no pixels reads NaN (not found). Pixel-level boxes,
    so about ±0.5 px; the learned detector replaces it for real use.
    """

    def __init__(self, min_pixels: int = 2) -> None:
        self.min_pixels = min_pixels

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(
                f"expected an RGB uint8 image of shape (H, W, 3), got {image.dtype} {image.shape}"
            )
        h, w = image.shape[:2]
        rgb = image.astype(np.int16)
        red = (rgb[..., 0] - rgb[..., 1] > 100) & (rgb[..., 0] - rgb[..., 2] > 100)
        dark = rgb.max(axis=2) < 128
        out = np.full(4, np.nan)
        for m, mask in enumerate((red, dark)):
            if mask.sum() < self.min_pixels:
                continue
            rows = np.flatnonzero(mask.any(axis=1))
            cols = np.flatnonzero(mask.any(axis=0))
            cx = (cols[0] + cols[-1] + 1) / 2
            cy = (rows[0] + rows[-1] + 1) / 2
            out[2 * m] = 2 * cx / w - 1
            out[2 * m + 1] = 2 * cy / h - 1
        return out
