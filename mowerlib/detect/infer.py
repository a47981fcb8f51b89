"""The detector's inference API: camera image → per-marker detections → readings."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mowerlib.detect.model import DetectorConfig, MarkerNet, decode_best
from mowerlib.detect.train import load_detector
from mowerlib.geometry import MARKER_NAMES

__all__ = ["MarkerDetection", "MarkerDetector", "benchmark_inference"]


@dataclass(frozen=True)
class MarkerDetection:
    """One marker in one image."""

    name: str
    found: bool  # confidence ≥ the detector's threshold
    confidence: float
    box_px: tuple[float, float, float, float]  # x0, y0, x1, y1, continuous pixel coordinates
    center_uv: tuple[float, float]  # box center, normalized to (−1, 1); NaN when not found


class MarkerDetector:
    """A trained `MarkerNet` behind a checked, gradient-free API.

    `detect(image)` → (stop button, logo) detections; `detect_batch(images)`; and calling the
    detector on an image gives the four readings (u1, v1, u2, v2) with NaN for a marker not
    found — the `marker_reader` the env's `"image"` source and the control loop take.
    """

    def __init__(self, model: MarkerNet, threads: int | None = 1) -> None:
        self.model = model.eval()
        self.config: DetectorConfig = model.config
        self.threads = threads

    @classmethod
    def load(cls, path: str | Path, threads: int | None = 1) -> MarkerDetector:
        model, _ = load_detector(path)
        return cls(model, threads)

    def _check(self, images: np.ndarray, batch: bool) -> np.ndarray:
        h, w = self.config.image_height, self.config.image_width
        want = "(B, H, W, 3)" if batch else "(H, W, 3)"
        ndim = 4 if batch else 3
        if not isinstance(images, np.ndarray):
            raise TypeError(f"expected a numpy RGB uint8 image {want}, got {type(images).__name__}")
        if images.dtype != np.uint8 or images.ndim != ndim or images.shape[-3:] != (h, w, 3):
            raise ValueError(
                f"expected an RGB uint8 image of shape {want} with H={h}, W={w}; got "
                f"{images.dtype} {images.shape}"
            )
        return images

    def raw_best(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Confidence (B, C) and best box (B, C, 4) px for a checked batch."""
        previous = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                conf, boxes = decode_best(self.model(torch.from_numpy(images)), self.config)
        finally:
            torch.set_num_threads(previous)
        return conf.numpy().astype(float), boxes.numpy().astype(float)

    def detect_batch(self, images: np.ndarray) -> list[tuple[MarkerDetection, ...]]:
        images = self._check(images, batch=True)
        conf, boxes = self.raw_best(np.ascontiguousarray(images))
        return [self._detections(conf[i], boxes[i]) for i in range(len(images))]

    def detect(self, image: np.ndarray) -> tuple[MarkerDetection, ...]:
        image = self._check(image, batch=False)
        return self.detect_batch(image[None])[0]

    def readings_batch(self, images: np.ndarray) -> np.ndarray:
        """(B, 4) readings, NaN where a marker is not found."""
        images = self._check(images, batch=True)
        conf, boxes = self.raw_best(np.ascontiguousarray(images))
        return self._readings(conf, boxes)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        image = self._check(image, batch=False)
        conf, boxes = self.raw_best(np.ascontiguousarray(image[None]))
        return self._readings(conf, boxes)[0]

    def _readings(self, conf: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        size = np.array([self.config.image_width, self.config.image_height], dtype=float)
        centers = (boxes[..., :2] + boxes[..., 2:]) / 2  # (B, C, 2) px
        uv = 2 * centers / size - 1
        uv[conf < self.config.conf_threshold] = np.nan
        return uv.reshape(len(uv), -1)  # (B, 4): u1, v1, u2, v2

    def _detections(self, conf: np.ndarray, boxes: np.ndarray) -> tuple[MarkerDetection, ...]:
        size = np.array([self.config.image_width, self.config.image_height], dtype=float)
        out = []
        for c, name in enumerate(MARKER_NAMES):
            found = bool(conf[c] >= self.config.conf_threshold)
            center = (boxes[c, :2] + boxes[c, 2:]) / 2
            uv = tuple(float(x) for x in 2 * center / size - 1) if found else (np.nan, np.nan)
            out.append(MarkerDetection(name, found, float(conf[c]),
                                       tuple(float(x) for x in boxes[c]), uv))  # fmt: skip
        return tuple(out)


def benchmark_inference(detector: MarkerDetector, n: int = 200, seed: int = 0) -> dict[str, float]:
    """Per-frame latency at batch 1 on the detector's thread count (milliseconds)."""
    import time

    rng = np.random.default_rng(seed)
    h, w = detector.config.image_height, detector.config.image_width
    frames = rng.integers(0, 256, size=(8, h, w, 3), dtype=np.uint8)
    for i in range(5):
        detector(frames[i % 8])
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        detector(frames[i % 8])
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1000
    return {"mean_ms": float(ms.mean()), "median_ms": float(np.median(ms)),
            "p95_ms": float(np.percentile(ms, 95)), "threads": detector.threads or 0}  # fmt: skip
