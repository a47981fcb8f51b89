"""Procedural ground textures of the field style: grass of many hues and blade densities,
dirt patches, gravel, paving, at 1 cm per texel (`make_ground_texture`)."""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["make_ground_texture", "TEXTURE_SCALE_PX_PER_M"]

TEXTURE_SCALE_PX_PER_M = 100  # ground-texture resolution: 1 cm per texel
_TEXTURE_EXTENT_M = (8.0, 9.0)  # (X span, Y span) of the texture patch on the ground


def _octave_noise(
    rng: np.random.Generator, shape: tuple[int, int], octaves: list[int]
) -> np.ndarray:
    """Sum of upsampled white noise at several coarse resolutions, normalized to [-1, 1]."""
    h, w = shape
    out = np.zeros(shape, np.float32)
    for cells, weight in zip(octaves, np.linspace(1.0, 0.35, len(octaves)), strict=True):
        small = rng.standard_normal((max(2, h // cells), max(2, w // cells))).astype(np.float32)
        out += weight * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    out -= out.mean()
    return out / (np.abs(out).max() + 1e-6)


def make_ground_texture(rng: np.random.Generator) -> np.ndarray:
    """One procedural ground texture (RGB uint8) of 1 cm texels on the ground plane."""
    h = int(_TEXTURE_EXTENT_M[1] * TEXTURE_SCALE_PX_PER_M)
    w = int(_TEXTURE_EXTENT_M[0] * TEXTURE_SCALE_PX_PER_M)
    kind = rng.choice(["grass", "grass", "grass", "patchy", "gravel", "paving"])
    if kind in ("grass", "patchy"):
        hue = rng.uniform(28, 52)  # OpenCV hue (0–180): yellow-green to green
        sat = rng.uniform(90, 220)
        val = rng.uniform(70, 180)
    elif kind == "gravel":
        hue, sat, val = rng.uniform(10, 30), rng.uniform(10, 60), rng.uniform(100, 190)
    else:
        hue, sat, val = rng.uniform(0, 30), rng.uniform(0, 70), rng.uniform(90, 200)
    hsv = np.empty((h, w, 3), np.float32)
    hsv[..., 0] = hue + 4 * _octave_noise(rng, (h, w), [200, 50])
    hsv[..., 1] = sat * (1 + 0.25 * _octave_noise(rng, (h, w), [150, 40]))
    hsv[..., 2] = val * (1 + rng.uniform(0.15, 0.4) * _octave_noise(rng, (h, w), [300, 60, 12, 3]))
    image = cv2.cvtColor(np.clip(hsv, 0, [180, 255, 255]).astype(np.uint8), cv2.COLOR_HSV2RGB)
    if kind in ("grass", "patchy"):  # blades: short strokes, darker and lighter than the base
        n_blades = int(rng.uniform(2000, 9000))
        base = cv2.cvtColor(np.uint8([[[hue, sat, val]]]), cv2.COLOR_HSV2RGB)[0, 0].astype(int)
        xy = rng.uniform([0, 0], [w, h], size=(n_blades, 2))
        angle = rng.normal(rng.uniform(0, np.pi), 0.6, n_blades)
        length = rng.uniform(3, 14, n_blades)
        shade = rng.uniform(0.55, 1.45, n_blades)
        # the arithmetic per blade done for all blades at once (the same IEEE operations, so
        # the same texture); int() and astype(int) both truncate towards zero
        colours = np.clip(base * shade[:, None], 0, 255).astype(int).tolist()
        cos = np.array([math.cos(a) for a in angle.tolist()])  # libm's, as per blade before
        sin = np.array([math.sin(a) for a in angle.tolist()])
        ends = np.column_stack([xy[:, 0] + length * cos, xy[:, 1] + length * sin])
        for start, end, colour in zip(xy.astype(int).tolist(), ends.astype(int).tolist(),
                                      colours, strict=True):  # fmt: skip
            cv2.line(image, start, end, colour, 1, cv2.LINE_AA)
    if kind == "patchy":  # bare dirt patches
        for _ in range(int(rng.integers(3, 12))):
            center = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            axes = (int(rng.uniform(20, 120)), int(rng.uniform(15, 80)))
            color = tuple(int(c) for c in rng.uniform([90, 65, 40], [150, 115, 80]))
            cv2.ellipse(image, center, axes, rng.uniform(0, 180), 0, 360, color, -1, cv2.LINE_AA)
    if kind == "gravel":
        for _ in range(int(rng.uniform(3000, 8000))):
            c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            grey = int(rng.uniform(60, 230))
            cv2.circle(image, c, int(rng.integers(1, 4)), (grey, grey, int(grey * 0.95)), -1)
    if kind == "paving":
        step = int(rng.uniform(30, 60))
        for x in range(0, w, step):
            cv2.line(image, (x, 0), (x, h), (60, 60, 60), 2)
        for y in range(0, h, step):
            cv2.line(image, (0, y), (w, y), (60, 60, 60), 2)
    return cv2.GaussianBlur(image, (0, 0), 0.7)
