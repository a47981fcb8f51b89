"""Labelling help for real photos: a colour-segmentation pre-labeller and a review sheet.

The pre-labeller proposes the stop button's box from red pixels, and the logo's from dark
pixels just behind it (higher in the image); a person then checks the proposals on the review
sheet (boxes drawn, one tile per image) and fixes them in a labelling tool such as CVAT or
Label Studio before the photos train the detector (`import_yolo_dataset`).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mowerlib.detect.labels import IMAGE_SUFFIXES, write_label_file
from mowerlib.geometry import MARKER_NAMES

__all__ = ["propose_boxes", "prelabel_folder", "draw_labels", "review_sheet", "BOX_COLORS"]

BOX_COLORS = ((0, 230, 255), (255, 0, 255))  # stop button cyan, logo magenta (RGB)


def _components(mask: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """Connected components as (area, box x0, y0, x1, y1)."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    out = []
    for k in range(1, n):
        x, y, w, h, area = stats[k]
        out.append((float(area), np.array([x, y, x + w, y + h], dtype=float)))
    return out


def propose_boxes(image: np.ndarray, min_area: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Proposed boxes (2, 4) px and whether each was found (2,), for an RGB uint8 image."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an RGB uint8 image (H, W, 3), got {image.dtype} {image.shape}")
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    hue, sat, val = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    red = ((hue <= 8) | (hue >= 170)) & (sat >= 100) & (val >= 60)
    kernel = np.ones((3, 3), np.uint8)
    red = cv2.morphologyEx(red.astype(np.uint8), cv2.MORPH_CLOSE, kernel)
    boxes = np.full((2, 4), np.nan)
    found = np.zeros(2, bool)
    candidates = []
    for area, box in _components(red):
        w, h = box[2] - box[0], box[3] - box[1]
        fill = area / max(w * h, 1)
        small = w <= 0.08 * image.shape[1] and h <= 0.08 * image.shape[1]  # not a red body
        if area >= min_area and small and fill > 0.35 and 0.15 < h / max(w, 1) < 3:
            candidates.append((area * fill, box))
    if not candidates:
        return boxes, found
    dark_mask = ((val < 80) & (sat < 220)).astype(np.uint8)
    dark = _components(cv2.morphologyEx(dark_mask, cv2.MORPH_CLOSE, kernel))
    best = None  # prefer a red blob with a dark logo-like blob just behind it
    for score, box in candidates:
        logo = _companion(box, dark, min_area)
        total = score * (3.0 if logo is not None else 1.0)
        if best is None or total > best[0]:
            best = (total, box, logo)
    boxes[0], found[0] = best[1], True
    if best[2] is not None:
        boxes[1], found[1] = best[2], True
    return boxes, found


def _companion(button: np.ndarray, dark: list, min_area: int) -> np.ndarray | None:
    """The dark compact blob behind a button (smaller y), within a few button sizes."""
    x0, y0, x1, y1 = button
    bw, bh = x1 - x0, y1 - y0
    best = None
    for area, box in dark:
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        dx, dy = cx - (x0 + x1) / 2, (y0 + y1) / 2 - cy
        w, h = box[2] - box[0], box[3] - box[1]
        plate_like = w < 4 * bw + 4 and h < 3 * bh + 3 and area > 0.4 * w * h
        if area >= min_area and plate_like and 0 < dy < 12 * bh + 20 and abs(dx) < 2 * bw + 6:
            distance = dx * dx + dy * dy
            if best is None or distance < best[0]:
                best = (distance, box)
    return None if best is None else best[1]


def prelabel_folder(images: str | Path, labels_out: str | Path) -> dict[str, int]:
    """Write proposed YOLO labels for every image in a folder; returns counts found per class."""
    images, labels_out = Path(images), Path(labels_out)
    labels_out.mkdir(parents=True, exist_ok=True)
    counts = {name: 0 for name in MARKER_NAMES} | {"images": 0}
    for path in sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"{path}: not a readable image")
        boxes, found = propose_boxes(bgr[..., ::-1].copy())
        h, w = bgr.shape[:2]
        write_label_file(labels_out / f"{path.stem}.txt", boxes, found, (w, h))
        counts["images"] += 1
        for k, name in enumerate(MARKER_NAMES):
            counts[name] += int(found[k])
    return counts


def draw_labels(
    image: np.ndarray, boxes: np.ndarray, present: np.ndarray, scale: int = 2
) -> np.ndarray:
    """An upscaled copy of the image with each present box drawn in its class colour."""
    big = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    for k in range(len(boxes)):
        if present[k]:
            x0, y0, x1, y1 = (float(v) * scale for v in boxes[k])
            cv2.rectangle(big, (int(x0) - 1, int(y0) - 1), (int(np.ceil(x1)), int(np.ceil(y1))),
                          BOX_COLORS[k], 1)  # fmt: skip
    return big


def review_sheet(
    images: np.ndarray,
    boxes: np.ndarray,
    present: np.ndarray,
    path: str | Path,
    captions: list[str] | None = None,
    columns: int = 4,
    scale: int = 2,
) -> Path:
    """Tile images with their boxes drawn into one PNG for a person to check."""
    tiles = []
    for i in range(len(images)):
        tile = draw_labels(images[i], boxes[i], present[i], scale)
        text = captions[i] if captions else str(i)
        cv2.putText(tile, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 2)
        cv2.putText(tile, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        tiles.append(tile)
    if not tiles:
        raise ValueError("review_sheet needs at least one image")
    blank = np.zeros_like(tiles[0])
    while len(tiles) % columns:
        tiles.append(blank)
    rows = [np.hstack(tiles[r : r + columns]) for r in range(0, len(tiles), columns)]
    sheet = np.vstack(rows)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), sheet[..., ::-1])
    return path
