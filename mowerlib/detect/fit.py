"""The rule that brings a photo of any size onto the detector's image, and its labels with it.

A photo is first made the camera's aspect ratio (16:9 by default), then resized:

- `letterbox` (the default): pad the short side equally on both ends with grey (114, the
  Ultralytics letterbox colour); nothing is lost, the markers come out smaller.
- `crop`: cut the long side equally on both ends; the markers keep their scale, and a marker
  left less than half inside the image is labelled absent (the generator's rule).

A photo that already has the aspect (within 1 %) is only resized. Boxes are continuous pixel
coordinates (pixel i spans [i, i + 1)), so the mapping is exact: t = (s − origin) · scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["FIT_RULES", "LETTERBOX_GREY", "FitTransform", "fit_transform", "fit_image", "fit_boxes"]

FIT_RULES = ("letterbox", "crop")
LETTERBOX_GREY = 114
ASPECT_TOLERANCE = 0.01  # relative; closer than this is "the same aspect", only resized


@dataclass(frozen=True)
class FitTransform:
    """Source pixels → target pixels: t = (s − origin) · scale, per axis."""

    source_size: tuple[int, int]  # (W, H) of the photo
    target_size: tuple[int, int]  # (W, H) of the detector's image
    origin: tuple[int, int]  # top-left of the 16:9 window in source pixels (< 0: padding)
    window: tuple[int, int]  # (W, H) of that window in source pixels
    rule: str

    @property
    def scale(self) -> np.ndarray:
        return np.array(self.target_size, float) / np.array(self.window, float)

    def forward(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes (..., 4) x0, y0, x1, y1 in source pixels → target pixels."""
        o = np.tile(np.array(self.origin, float), 2)
        return (np.asarray(boxes, float) - o) * np.tile(self.scale, 2)

    def inverse(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes (..., 4) in target pixels → source pixels."""
        o = np.tile(np.array(self.origin, float), 2)
        return np.asarray(boxes, float) / np.tile(self.scale, 2) + o


def fit_transform(
    source_size: tuple[int, int], target_size: tuple[int, int], rule: str = "letterbox"
) -> FitTransform:
    """The window of the photo that becomes the detector's image, by `rule` (see the module)."""
    if rule not in FIT_RULES:
        raise ValueError(f"fit rule must be one of {FIT_RULES}, got {rule!r}")
    (iw, ih), (w, h) = source_size, target_size
    if abs(iw / ih - w / h) <= ASPECT_TOLERANCE * (w / h):
        return FitTransform((iw, ih), (w, h), (0, 0), (iw, ih), rule)
    wide = iw / ih > w / h  # the photo is wider than the camera
    if (rule == "crop") == wide:  # crop a wide photo's width, or pad a tall photo's width
        cw, ch = round(ih * w / h), ih
    else:
        cw, ch = iw, round(iw * h / w)
    return FitTransform((iw, ih), (w, h), ((iw - cw) // 2, (ih - ch) // 2), (cw, ch), rule)


def fit_image(image: np.ndarray, transform: FitTransform) -> np.ndarray:
    """The photo (H, W, C) cut or padded to the transform's window, resized to its target."""
    ih, iw = image.shape[:2]
    if (iw, ih) != transform.source_size:
        raise ValueError(f"image is {iw}×{ih}, the transform is for {transform.source_size}")
    (ox, oy), (cw, ch) = transform.origin, transform.window
    top, left = max(0, -oy), max(0, -ox)
    bottom, right = max(0, oy + ch - ih), max(0, ox + cw - iw)
    window = image[max(0, oy) : min(ih, oy + ch), max(0, ox) : min(iw, ox + cw)]
    if top or left or bottom or right:
        window = cv2.copyMakeBorder(window, top, bottom, left, right, cv2.BORDER_CONSTANT,
                                    value=(LETTERBOX_GREY,) * 3)  # fmt: skip
    if window.shape[1::-1] == tuple(transform.target_size):
        return np.ascontiguousarray(window)
    shrink = cw >= transform.target_size[0]
    interpolation = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return cv2.resize(window, transform.target_size, interpolation=interpolation)


def fit_boxes(
    boxes: np.ndarray, present: np.ndarray, transform: FitTransform
) -> tuple[np.ndarray, np.ndarray, int]:
    """Boxes (C, 4) source px → target px, clipped to the image; returns (boxes, present,
    number of markers dropped because under half of the box stayed inside)."""
    out = np.full(np.shape(boxes), np.nan)
    kept = np.zeros(len(present), bool)
    size = np.array(transform.target_size, float)
    dropped = 0
    for k in np.flatnonzero(present):
        t = transform.forward(boxes[k])
        lo, hi = np.clip(t[:2], 0, size), np.clip(t[2:], 0, size)
        full = np.prod(t[2:] - t[:2])
        if full > 0 and np.prod(np.maximum(hi - lo, 0)) / full >= 0.5:
            out[k], kept[k] = np.concatenate([lo, hi]), True
        else:
            dropped += 1
    return out, kept, dropped
