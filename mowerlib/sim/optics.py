"""The camera's optics and sensor on a field frame: light, gain, white balance, gamma, blur,
sensor noise, JPEG — the last steps of `mowerlib.sim.field.FieldRenderer.render`.

`draw_optics` draws a frame's settings from its generator; `develop` turns the drawn float
image into the sensor's 8-bit image and `jpeg` compresses and decodes it. Every step is per
pixel or a small filter, so a frame that differs from a known one only inside a box can be
developed there alone (`develop_box`, `jpeg_box`) and gives the frame developed whole, bit
for bit: a trial's fixed scene, where only the mower moves, costs the mower's part of the
image per frame instead of all of it (tests/test_field_render_cache.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Optics", "draw_optics", "develop", "jpeg", "develop_box", "jpeg_box", "grow"]

_MCU = 16  # JPEG's block of 4:2:0 colour (libjpeg's default): the grid a box is snapped to
_UPSAMPLE_REACH_PX = 8  # ≥ how far a changed block's decoded colour reaches (fancy upsampling)


@dataclass(frozen=True)
class Optics:
    """One frame's optics and sensor, as drawn."""

    gain: float
    balance: np.ndarray  # (3,) white balance
    gamma: float
    kernel: np.ndarray | None  # a motion-blur kernel, or None for a Gaussian blur of `sigma`
    sigma: float
    noise: np.ndarray  # (H, W, 3) float64, the sensor noise added before quantisation
    quality: int  # JPEG quality

    @property
    def reach(self) -> int:
        """How far (px) the blur carries a pixel's value: at least its kernel's radius."""
        if self.kernel is not None:
            return len(self.kernel)
        if self.sigma <= 0.15:
            return 0
        return (round(self.sigma * 4 * 2 + 1) | 1) // 2 + 1  # OpenCV's size for a float image


def draw_optics(rng: np.random.Generator, style, light, shape, memo: dict | None = None) -> Optics:
    """A frame's optics from `rng`, in the order `render` has always drawn them. `memo` (a
    dict kept by the caller) remembers the last noise field by the generator's state: a trial
    re-seeds its scene each frame, so the same ~170,000 draws need not be made again."""
    gain = rng.uniform(*style.gain)
    balance = rng.uniform(0.9, 1.1, 3)
    gamma = rng.uniform(0.8, 1.25)
    kernel, sigma = None, 0.0
    if rng.random() < style.motion_blur_probability:
        length = int(rng.integers(2, 4))
        kernel = np.zeros((length, length), np.float32)
        kernel[length // 2, :] = 1.0 / length
        rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), rng.uniform(0, 180), 1)
        kernel = cv2.warpAffine(kernel, rot, (length, length))
        kernel = kernel / max(kernel.sum(), 1e-6)
    else:
        sigma = rng.uniform(*style.blur_sigma_px)
    key = (rng.bit_generator.state, light.noise_gain, tuple(shape))
    if memo is not None and memo.get("key") == key:
        noise = memo["noise"]
        rng.bit_generator.state = memo["after"]
    else:
        noise = rng.normal(0, rng.uniform(*style.noise_sigma) * light.noise_gain, shape)
        if memo is not None:
            memo.update(key=key, noise=noise, after=rng.bit_generator.state)
    quality = int(rng.integers(style.jpeg_quality[0], style.jpeg_quality[1] + 1))
    return Optics(gain, balance, gamma, kernel, sigma, noise, quality)


def _blur(image: np.ndarray, optics: Optics) -> np.ndarray:
    if optics.kernel is not None:
        return cv2.filter2D(image, -1, optics.kernel)
    if optics.sigma > 0.15:
        return cv2.GaussianBlur(image, (0, 0), optics.sigma)
    return image


def _expose(image: np.ndarray, light, optics: Optics) -> np.ndarray:
    """Light, gain, white balance and gamma (float64, 0–255 scale)."""
    lit = light.apply(image) * (optics.gain * optics.balance) / 255.0
    return 255.0 * np.clip(lit, 0, 1) ** optics.gamma


def develop(image: np.ndarray, light, optics: Optics) -> np.ndarray:
    """The drawn float image (H, W, 3), 0–255 scale → the sensor's uint8 image."""
    image = _blur(_expose(image, light, optics), optics) + optics.noise
    return np.clip(image, 0, 255).astype(np.uint8)


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """Compressed at `quality` and decoded (RGB uint8)."""
    ok, buf = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError(f"OpenCV could not JPEG-encode a {image.shape} image")
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()


def grow(box, margin: int, shape, snap: int = 1) -> tuple[int, int, int, int]:
    """Box (y0, y1, x0, x1) grown by `margin` px, its start snapped down and its end up to
    multiples of `snap`, clipped to an image of `shape`."""
    y0, y1, x0, x1 = box
    h, w = shape[:2]
    y0, x0 = max(0, y0 - margin) // snap * snap, max(0, x0 - margin) // snap * snap
    y1, x1 = min(h, -(-(y1 + margin) // snap) * snap), min(w, -(-(x1 + margin) // snap) * snap)
    return y0, y1, x0, x1


def develop_box(image: np.ndarray, light, optics: Optics, box) -> tuple[tuple, np.ndarray]:
    """`develop` of the part of `image` that a change inside `box` reaches: → (that part's
    box, its uint8 pixels), equal to the same part of the frame developed whole."""
    reach = optics.reach
    out = grow(box, reach, image.shape)
    y0, y1, x0, x1 = grow(out, reach, image.shape)  # what the blur there reads
    oy0, oy1, ox0, ox1 = out
    crop = _blur(_expose(image[y0:y1, x0:x1], light, optics), optics)
    crop = crop[oy0 - y0 : oy1 - y0, ox0 - x0 : ox1 - x0]
    crop = crop + optics.noise[oy0:oy1, ox0:ox1]
    return out, np.clip(crop, 0, 255).astype(np.uint8)


def jpeg_box(sensor: np.ndarray, decoded: np.ndarray, quality: int, box,
             pixels: np.ndarray) -> np.ndarray:  # fmt: skip
    """`jpeg` of the sensor image `sensor` (whose `jpeg` is `decoded`) with `box` replaced by
    `pixels`: only the 16-px blocks around the box are compressed and decoded again."""
    blocks = grow(box, 0, sensor.shape, snap=_MCU)  # the 16-px blocks the change touches
    out = grow(blocks, _UPSAMPLE_REACH_PX, sensor.shape)  # the decoded pixels it reaches
    y0, y1, x0, x1 = grow(blocks, _MCU, sensor.shape, snap=_MCU)  # decoded with a margin
    crop = sensor[y0:y1, x0:x1].copy()
    by0, by1, bx0, bx1 = box
    crop[by0 - y0 : by1 - y0, bx0 - x0 : bx1 - x0] = pixels
    part = jpeg(crop, quality)
    frame = decoded.copy()
    oy0, oy1, ox0, ox1 = out
    frame[oy0:oy1, ox0:ox1] = part[oy0 - y0 : oy1 - y0, ox0 - x0 : ox1 - x0]
    return frame
