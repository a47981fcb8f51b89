"""Import the exports that labelling tools really write into our YOLO layout.

The format is detected from the folder (`detect_format`; a .zip is unpacked first):

- `ultralytics` (Ultralytics; CVAT "Ultralytics YOLO Detection"; a mowerlib dataset):
  `data.yaml` with `names`, splits as folders or .txt lists, `labels/` beside `images/`;
- `label-studio-yolo` (Label Studio "YOLO"): `classes.txt`, optional `notes.json`, flat
  `images/` and `labels/`;
- `cvat-yolo` (CVAT "YOLO 1.1"): `obj.names`, `obj.data`, `train.txt` (and `valid.txt`),
  `obj_train_data/` holding the labels (and the images, with "Save images");
- `label-studio-coco` (Label Studio "COCO"): `result.json`, `images/`; Label Studio truncates
  its COCO boxes to whole pixels, so prefer its YOLO export;
- `cvat-coco` (CVAT "COCO 1.0"): `annotations/instances_<subset>.json`, `images/` (or
  `images/<subset>/`);
- `coco`: any other folder with one COCO instances `*.json` beside the images;
- `label-studio-json` (Label Studio "JSON" or "JSON-MIN"): the task list itself, the boxes
  as Label Studio stores them; the photos by the tasks' URLs (`image_dir`: where they are).

Classes are matched by name (case, spaces and hyphens ignored): `stop_button` and `logo`;
other classes (e.g. `mower`) are skipped. An export that brings its own splits (two or more of
train/val/test) keeps them; a flat one is split by a seeded permutation in stated fractions.
Photos of another size go through `mowerlib.detect.fit` (letterbox or crop). Every error
names the file and the line.
"""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

import cv2
import numpy as np

from mowerlib.detect.coco import read_coco_export
from mowerlib.detect.export_items import ExportItem, LabelledExport
from mowerlib.detect.fit import fit_boxes, fit_image, fit_transform
from mowerlib.detect.label_studio import is_label_studio_json, read_label_studio_json
from mowerlib.detect.labels import (
    SPLITS,
    LabelError,
    split_counts,
    write_data_yaml,
    write_label_file,
)
from mowerlib.detect.yolo_exports import read_cvat_yolo, read_label_studio_yolo, read_ultralytics
from mowerlib.geometry import MARKER_NAMES

__all__ = [
    "FORMATS",
    "ExportItem",
    "LabelledExport",
    "detect_format",
    "read_export",
    "import_export",
]

FORMATS = {
    "ultralytics": "Ultralytics YOLO (data.yaml)",
    "label-studio-yolo": "Label Studio YOLO (classes.txt, images/, labels/)",
    "cvat-yolo": "CVAT YOLO 1.1 (obj.names, obj.data, obj_<subset>_data/)",
    "label-studio-coco": "Label Studio COCO (result.json, images/)",
    "cvat-coco": "CVAT COCO 1.0 (annotations/instances_<subset>.json, images/)",
    "coco": "COCO instances JSON",
    "label-studio-json": "Label Studio JSON / JSON-MIN (a list of tasks)",
}
DEFAULT_SPLIT_FRACTIONS = (0.8, 0.1, 0.1)


def detect_format(root: str | Path) -> str:
    """The export format of a folder, from the files each tool writes (see the module)."""
    root = Path(root)
    if root.is_file() and root.suffix.lower() == ".json":
        return "label-studio-json" if is_label_studio_json(root) else "coco"
    if not root.is_dir():
        raise LabelError(f"{root}: not a folder, a .zip or a .json holding a labelling export")
    if (root / "data.yaml").exists():
        return "ultralytics"
    if (root / "obj.names").exists() or (root / "obj.data").exists():
        return "cvat-yolo"
    if (root / "classes.txt").exists() and (root / "labels").is_dir():
        return "label-studio-yolo"
    if (root / "result.json").exists():
        return "label-studio-coco"
    if list((root / "annotations").glob("instances_*.json")):
        return "cvat-coco"
    if list(root.glob("*.json")):
        one = sorted(root.glob("*.json"))[0]
        return "label-studio-json" if is_label_studio_json(one) else "coco"
    found = sorted(p.name for p in root.iterdir())[:12]
    raise LabelError(
        f"{root}: no known labelling export here (found {found}); expected data.yaml "
        "(Ultralytics), obj.names + obj.data (CVAT YOLO 1.1), classes.txt + labels/ (Label "
        "Studio YOLO), result.json (Label Studio COCO), annotations/instances_*.json (CVAT "
        "COCO 1.0), a COCO *.json or a Label Studio JSON task list"
    )


def read_export(
    source: str | Path, format: str = "auto", image_dir: str | Path | None = None
) -> LabelledExport:
    """Read a labelling export's index: its format, classes and photos (labels read later)."""
    root = Path(source)
    entries = [p for p in root.iterdir() if not p.name.startswith(".")] if root.is_dir() else []
    if len(entries) == 1 and entries[0].is_dir() and entries[0].name not in ("images", "labels"):
        root = entries[0]  # a zip of the export's folder, not of its contents
    fmt = detect_format(root) if format == "auto" else format
    if fmt not in FORMATS:
        raise ValueError(f"format must be 'auto' or one of {list(FORMATS)}, got {format!r}")
    image_dir = Path(image_dir) if image_dir is not None else None
    if fmt == "ultralytics":
        return read_ultralytics(root, image_dir)
    if fmt == "label-studio-yolo":
        return read_label_studio_yolo(root, image_dir)
    if fmt == "cvat-yolo":
        return read_cvat_yolo(root, image_dir)
    if fmt == "label-studio-json":
        files = [root] if root.is_file() else sorted(root.glob("*.json"))
        if len(files) != 1:
            raise LabelError(f"{root}: expected one Label Studio *.json, found {files}")
        return read_label_studio_json(files[0], image_dir)
    if root.is_file():  # a COCO .json given by itself
        root = root.parent
    return read_coco_export(root, fmt, image_dir)


def _assign_splits(export: LabelledExport, fractions, seed: int) -> list[str]:
    if export.has_splits:
        return [item.split or "train" for item in export.items]
    n = len(export.items)
    order = np.random.default_rng(seed).permutation(n)
    splits = np.empty(n, object)
    splits[order] = np.repeat(SPLITS, split_counts(n, fractions))
    return list(splits)


def import_export(
    source: str | Path,
    out: str | Path,
    size: tuple[int, int] = (320, 180),
    format: str = "auto",
    fit: str = "letterbox",
    split_fractions: tuple[float, float, float] = DEFAULT_SPLIT_FRACTIONS,
    split_seed: int = 0,
    image_dir: str | Path | None = None,
) -> dict:
    """Import a labelling export (folder or .zip) into our YOLO layout at `out`, images at
    `size`; returns a report: the format, the split rule, counts per split and class."""
    source = Path(source)
    if source.suffix.lower() == ".zip":
        with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(source) as archive:
            archive.extractall(tmp)
            report = import_export(tmp, out, size, format, fit, split_fractions, split_seed,
                                   image_dir)  # fmt: skip
            report["source"] = str(source)
            return report
    export = read_export(source, format, image_dir)
    if not export.items:
        raise LabelError(f"{source}: the {FORMATS[export.format]} export lists no images")
    splits = _assign_splits(export, split_fractions, split_seed)
    out = Path(out)
    for split in SPLITS:  # every split folder, even an empty one (training reads val/)
        for folder in ("images", "labels"):
            (out / folder / split).mkdir(parents=True, exist_ok=True)
    counts = {s: 0 for s in SPLITS}
    markers = {name: 0 for name in MARKER_NAMES}
    refit = dropped = 0
    used: set[str] = set()
    for item, split in zip(export.items, splits, strict=True):
        bgr = cv2.imread(str(item.image), cv2.IMREAD_COLOR)
        if bgr is None:
            raise LabelError(f"{item.image}: not a readable image")
        source_size = (bgr.shape[1], bgr.shape[0])
        boxes, present = item.labels(source_size, export.remap, export.names)  # checks each line
        transform = fit_transform(source_size, size, fit)
        refit += transform.window != source_size
        boxes, present, lost = fit_boxes(boxes, present, transform)
        dropped += lost
        name = item.image.stem
        while name in used:  # the same file name in two subsets
            name += "_"
        used.add(name)
        write_label_file(out / "labels" / split / f"{name}.txt", boxes, present, size)
        cv2.imwrite(str(out / "images" / split / f"{name}.png"), fit_image(bgr, transform))
        counts[split] += 1
        for k, marker in enumerate(MARKER_NAMES):
            markers[marker] += int(present[k])
    seeded = f"seeded permutation, fractions {tuple(split_fractions)}, seed {split_seed}"
    split_rule = "as exported" if export.has_splits else seeded
    report = {
        "format": export.format,
        "format_title": FORMATS[export.format],
        "source": str(source),
        "counts": {s: c for s, c in counts.items() if c},
        "split": split_rule,
        "markers": markers,
        "fit": {"rule": fit, "photos_refit": int(refit), "markers_dropped": int(dropped)},
        "classes": {MARKER_NAMES[ours]: export.names[c] for c, ours in export.remap.items()},
        "unlabelled_tasks_left_out": export.unlabelled,
    }
    write_data_yaml(out, {"source": str(source), "import": report})
    return report
