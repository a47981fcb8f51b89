"""Detector metrics: mAP (torchmetrics, COCO protocol), center error, miss and false-positive
rates — what `mowerlib detector eval` writes."""

from __future__ import annotations

import contextlib
import io
from typing import Any

import numpy as np

from mowerlib.detect.infer import MarkerDetector
from mowerlib.detect.labels import LabelledSplit
from mowerlib.geometry import MARKER_NAMES

__all__ = [
    "evaluate_detector",
    "detection_metrics",
    "coco_map",
    "center_errors",
    "predict_split",
    "matched_center_errors",
]


def coco_map(
    conf: np.ndarray, pred_boxes: np.ndarray, true_boxes: np.ndarray, present: np.ndarray
) -> dict[str, Any]:
    """mAP@0.5 and mAP@0.5:0.95, overall and per class, by pycocotools' COCOeval (the reference
    implementation; torchmetrics wraps it too but needs torchvision, which cannot be installed
    beside this torch build)."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    n, c = conf.shape
    images = [{"id": i, "width": 1, "height": 1} for i in range(n)]
    categories = [{"id": k, "name": MARKER_NAMES[k]} for k in range(c)]
    annotations, detections = [], []
    for i in range(n):
        for k in range(c):
            x0, y0, x1, y1 = (float(v) for v in pred_boxes[i, k])
            detections.append({"image_id": i, "category_id": k, "score": float(conf[i, k]),
                               "bbox": [x0, y0, x1 - x0, y1 - y0]})  # fmt: skip
            if present[i, k]:
                x0, y0, x1, y1 = (float(v) for v in true_boxes[i, k])
                annotations.append({"id": len(annotations) + 1, "image_id": i, "category_id": k,
                                    "bbox": [x0, y0, x1 - x0, y1 - y0], "iscrowd": 0,
                                    "area": (x1 - x0) * (y1 - y0)})  # fmt: skip
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = {"images": images, "annotations": annotations, "categories": categories}
        gt.createIndex()
        dt = gt.loadRes(detections) if detections else COCO()

        def run(cat_ids: list[int]) -> tuple[float, float]:
            ev = COCOeval(gt, dt, "bbox")
            ev.params.catIds = cat_ids
            ev.params.areaRng = [[0, 1e10]]  # one range: the markers are all "small" in COCO terms
            ev.params.areaRngLbl = ["all"]
            ev.evaluate()
            ev.accumulate()
            precision = ev.eval["precision"][:, :, :, 0, -1]  # (T iou, R recall, K classes)
            valid = precision > -1
            map_all = float(precision[valid].mean()) if valid.any() else float("nan")
            p50 = precision[0]
            map_50 = float(p50[p50 > -1].mean()) if (p50 > -1).any() else float("nan")
            return map_50, map_all

        overall = run(list(range(c)))
        per_class = {MARKER_NAMES[k]: run([k]) for k in range(c)}
    return {"map50": overall[0], "map50_95": overall[1], "per_class": per_class}


def center_errors(pred_boxes: np.ndarray, true_boxes: np.ndarray) -> np.ndarray:
    """Distance (...,) in pixels between the centers of boxes (..., 4) x0, y0, x1, y1."""
    centers_pred = (pred_boxes[..., :2] + pred_boxes[..., 2:]) / 2
    centers_true = (true_boxes[..., :2] + true_boxes[..., 2:]) / 2
    return np.linalg.norm(centers_pred - centers_true, axis=-1)


def detection_metrics(
    conf: np.ndarray,
    pred_boxes: np.ndarray,
    true_boxes: np.ndarray,
    present: np.ndarray,
    threshold: float,
) -> dict[str, Any]:
    """Metrics from best-per-class predictions: conf (N, C), pred_boxes (N, C, 4) px, and the
    labels true_boxes (N, C, 4) px, present (N, C)."""
    maps = coco_map(conf, pred_boxes, true_boxes, present)
    found = conf >= threshold
    matched = found & present
    err = center_errors(pred_boxes, true_boxes)  # (N, C) px
    per_class = {}
    for k, name in enumerate(MARKER_NAMES):
        per_class[name] = {
            "map50": maps["per_class"][name][0],
            "map50_95": maps["per_class"][name][1],
            "center_error_px": _summary(err[:, k][matched[:, k]]),
            "miss_rate": _rate(~found[:, k] & present[:, k], present[:, k]),
            "false_positive_rate": _rate(found[:, k] & ~present[:, k], ~present[:, k]),
        }
    return {
        "map50": maps["map50"],
        "map50_95": maps["map50_95"],
        "center_error_px": _summary(err[matched]),
        "miss_rate": _rate(~found & present, present),
        "false_positive_rate": _rate(found & ~present, ~present),
        "per_class": per_class,
        "n_images": len(conf),
        "n_markers_present": int(present.sum()),
        "n_markers_absent": int((~present).sum()),
        "threshold": threshold,
    }


def _summary(errors: np.ndarray) -> dict[str, float | None]:
    if len(errors) == 0:
        return {"mean": None, "median": None, "p95": None, "n": 0}
    return {
        "mean": float(np.mean(errors)),
        "median": float(np.median(errors)),
        "p95": float(np.percentile(errors, 95)),
        "n": int(len(errors)),
    }


def _rate(events: np.ndarray, population: np.ndarray) -> float | None:
    total = int(population.sum())
    return float(events.sum() / total) if total else None


def predict_split(
    detector: MarkerDetector, split: LabelledSplit, batch: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """The detector's confidence (N, C) and best box (N, C, 4) px on every image of a split."""
    confs, boxes = [], []
    for i in range(0, len(split), batch):
        c, b = detector.raw_best(np.ascontiguousarray(split.images[i : i + batch]))
        confs.append(c)
        boxes.append(b)
    return np.concatenate(confs), np.concatenate(boxes)


def evaluate_detector(detector: MarkerDetector, split: LabelledSplit, batch: int = 64) -> dict:
    """Run the detector over a loaded split and compute `detection_metrics`."""
    conf, pred = predict_split(detector, split, batch)
    true = np.nan_to_num(split.boxes)
    return detection_metrics(conf, pred, true, split.present, detector.config.conf_threshold)


def matched_center_errors(
    detector: MarkerDetector, split: LabelledSplit, batch: int = 64
) -> dict[str, np.ndarray]:
    """Per marker, the center errors (px) of the detections matched to a present marker —
    the values `evaluate_detector` summarises, for a histogram."""
    conf, pred = predict_split(detector, split, batch)
    err = center_errors(pred, np.nan_to_num(split.boxes))  # (N, C)
    matched = (conf >= detector.config.conf_threshold) & split.present
    return {name: err[matched[:, k], k] for k, name in enumerate(MARKER_NAMES)}
