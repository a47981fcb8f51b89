"""Ground textures: photographs that scikit-image ships (grass, gravel, brick) tinted to
colour, and two procedural ones (smooth noise, a checker), all as (S, S, 3) uint8 RGB."""

from __future__ import annotations

import cv2
import numpy as np

from mowerlib.world.mujoco.config import GROUND_TEXTURES

__all__ = ["ground_texture", "TEXTURE_SIZE"]

TEXTURE_SIZE = 512  # px, the photographs' own size
# base RGB of each photograph's tint (a grey photograph times a colour, jittered per seed)
_PHOTO_TINTS = {
    "grass": (0.45, 0.75, 0.30),
    "gravel": (0.80, 0.76, 0.70),
    "brick": (0.85, 0.50, 0.38),
}


def _photo(name: str) -> np.ndarray:
    try:
        import skimage.data
    except ImportError as exc:  # pragma: no cover - pinned in environment.txt
        raise ImportError("photo textures need scikit-image: pip install scikit-image") from exc
    image = getattr(skimage.data, name)()
    if image.ndim == 3:
        image = cv2.cvtColor(image[..., :3], cv2.COLOR_RGB2GRAY)
    return cv2.resize(image, (TEXTURE_SIZE, TEXTURE_SIZE), interpolation=cv2.INTER_AREA)


def ground_texture(name: str, seed: int = 0) -> np.ndarray:
    """The named ground texture (see `GROUND_TEXTURES`), (512, 512, 3) uint8 RGB; the seed
    jitters the tint of the photographs and draws the procedural ones."""
    if name not in GROUND_TEXTURES:
        raise ValueError(f"texture must be one of {GROUND_TEXTURES}, got {name!r}")
    rng = np.random.default_rng([seed, 31])
    if name in _PHOTO_TINTS:
        grey = _photo(name).astype(np.float32) / 255.0
        tint = np.clip(np.array(_PHOTO_TINTS[name]) * rng.uniform(0.8, 1.2, 3), 0, 1)
        rgb = grey[..., None] * tint * rng.uniform(0.9, 1.3)
    elif name == "noise":  # smooth coloured noise: soil and dry grass
        rgb = np.zeros((TEXTURE_SIZE, TEXTURE_SIZE, 3), np.float32)
        for scale in (4, 16, 64):
            coarse = rng.normal(0, 1, (scale, scale, 3)).astype(np.float32)
            rgb += cv2.resize(coarse, (TEXTURE_SIZE, TEXTURE_SIZE), interpolation=cv2.INTER_CUBIC)
        base = rng.uniform([0.25, 0.35, 0.12], [0.55, 0.60, 0.30])
        rgb = base * (1 + 0.12 * rgb.mean(axis=2, keepdims=True)) + 0.015 * rgb
    else:  # checker: a paved yard
        cells = int(rng.integers(4, 9))
        ij = np.indices((TEXTURE_SIZE, TEXTURE_SIZE)) * cells // TEXTURE_SIZE
        light = ((ij[0] + ij[1]) % 2).astype(np.float32)
        a, b = rng.uniform(0.3, 0.5), rng.uniform(0.55, 0.8)
        rgb = np.repeat((a + (b - a) * light)[..., None], 3, axis=2)
    return np.clip(rgb * 255.0, 0, 255).astype(np.uint8)
