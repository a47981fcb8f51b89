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
- `coco`: any other folder with one COCO instances `*.json` beside the images.

Classes are matched by name (case, spaces and hyphens ignored): `stop_button` and `logo`;
other classes (e.g. `mower`) are skipped. An export that brings its own splits (two or more of
train/val/test) keeps them; a flat one is split by a seeded permutation in stated fractions.
Photos of another size go through `mowerlib.detect.fit` (letterbox or crop). Every error
names the file and the line.
"""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mowerlib.detect.coco import read_coco
from mowerlib.detect.fit import fit_boxes, fit_image, fit_transform
from mowerlib.detect.labels import (
    IMAGE_SUFFIXES,
    SPLITS,
    LabelError,
    class_remap,
    read_label_file,
    read_names_file,
    read_obj_data,
    split_counts,
    write_data_yaml,
    write_label_file,
)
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
}
DEFAULT_SPLIT_FRACTIONS = (0.8, 0.1, 0.1)
_SUBSET_NAMES = {"train": "train", "training": "train", "default": None, "val": "val",
                 "valid": "val", "validation": "val", "test": "test"}  # fmt: skip


@dataclass
class ExportItem:
    """One photo of an export: its file, the split the export put it in (None: flat), and its
    labels — a YOLO label file (read once the image size is known) or boxes from COCO."""

    image: Path
    split: str | None = None
    label_file: Path | None = None
    boxes_px: np.ndarray | None = None  # (2, 4) source pixels, COCO only
    present: np.ndarray | None = None  # (2,)
    size: tuple[int, int] | None = None  # (W, H) the COCO file states
    where: str = ""  # the COCO line that states the image, for errors

    def labels(
        self, size: tuple[int, int], remap: dict[int, int], names: dict[int, str]
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.boxes_px is not None:
            if self.size is not None and tuple(self.size) != tuple(size):
                raise LabelError(f"{self.where}: states {self.size[0]}×{self.size[1]}, but "
                                 f"{self.image} is {size[0]}×{size[1]}")  # fmt: skip
            return self.boxes_px.copy(), self.present.copy()
        if self.label_file is None:
            return np.full((2, 4), np.nan), np.zeros(2, bool)
        return read_label_file(self.label_file, size, remap, names)


@dataclass
class LabelledExport:
    """An export read into memory (labels of YOLO items are read at import)."""

    format: str
    root: Path
    names: dict[int, str]  # the export's class ids → names
    remap: dict[int, int]  # the export's class ids → ours
    items: list[ExportItem]

    @property
    def has_splits(self) -> bool:
        return len({i.split for i in self.items} - {None}) >= 2


def _images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)


def detect_format(root: str | Path) -> str:
    """The export format of a folder, from the files each tool writes (see the module)."""
    root = Path(root)
    if not root.is_dir():
        raise LabelError(f"{root}: not a folder (or a .zip) holding a labelling export")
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
        return "coco"
    found = sorted(p.name for p in root.iterdir())[:12]
    raise LabelError(
        f"{root}: no known labelling export here (found {found}); expected data.yaml "
        "(Ultralytics), obj.names + obj.data (CVAT YOLO 1.1), classes.txt + labels/ (Label "
        "Studio YOLO), result.json (Label Studio COCO), annotations/instances_*.json (CVAT "
        "COCO 1.0) or a COCO *.json"
    )


def _find_image(root: Path, relative: str, image_dir: Path | None, where: str) -> Path:
    relative = relative.strip().replace("\\", "/")
    candidates = [root / relative]
    if relative.startswith("data/"):  # CVAT YOLO 1.1 lists data/obj_train_data/NAME
        candidates.append(root / relative[len("data/") :])
    name = Path(relative).name
    candidates += [root / "images" / name, *(root / "images").glob(f"*/{name}")]
    if image_dir is not None:
        candidates.append(Path(image_dir) / name)
    for path in candidates:
        if path.is_file():
            return path
    hint = "export with images ('Save images' in CVAT) or pass the photo folder as image_dir"
    raise LabelError(f"{where}: image {relative!r} not found in {root}; {hint}")


def _read_ultralytics(root: Path, image_dir: Path | None) -> LabelledExport:
    import yaml

    path = root / "data.yaml"
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f", line {mark.line + 1}" if mark is not None else ""
        raise LabelError(f"{path}{line}: not valid YAML ({exc})") from None
    names = data.get("names")
    if isinstance(names, list):
        names = dict(enumerate(names))
    if not isinstance(names, dict):
        raise LabelError(f"{path}: 'names' must map class ids to names, got {names!r}")
    names = {int(k): str(v) for k, v in names.items()}
    base = Path(data["path"]) if data.get("path") else root
    base = base if base.is_absolute() and base.is_dir() else root / base
    base = base if base.is_dir() else root  # a path from the exporting machine
    items, seen, missing = [], set(), []
    stated = any(data.get(split) for split in SPLITS)
    for split in SPLITS:  # no split stated: the images/<split>/ folders there are
        entry = data.get(split) if stated else f"images/{split}"
        if not stated and not (base / entry).is_dir():
            continue
        for value in entry if isinstance(entry, list) else [entry]:
            if not value or str(value) in seen:  # val: == train: in small Ultralytics sets
                continue
            seen.add(str(value))
            where = base / str(value)
            if where.suffix == ".txt":
                lines = where.read_text().splitlines() if where.exists() else None
                if lines is None:
                    raise LabelError(f"{path}: {split}: {value!r} not found at {where}")
                images = [_find_image(base, line, image_dir, f"{where}, line {n}")
                          for n, line in enumerate(lines, 1) if line.strip()]  # fmt: skip
            elif where.is_dir():
                images = _images_in(where)
            else:  # a stated split that is not there (a mowerlib dataset states all three)
                missing.append(f"{split}: {value!r}")
                continue
            for image in images:
                parts = list(image.parts)  # Ultralytics: the last images/ becomes labels/
                k = len(parts) - 1 - parts[::-1].index("images") if "images" in parts else None
                if k is not None:
                    parts[k] = "labels"
                label = (Path(*parts) if k is not None else image).with_suffix(".txt")
                items.append(ExportItem(image, split, label))
    if missing and not items:
        raise LabelError(f"{path}: {', '.join(missing)}: neither a folder nor a .txt list")
    if len(seen) - len(missing) == 1:  # one folder for everything: a flat export
        for item in items:
            item.split = None
    return LabelledExport("ultralytics", root, names, class_remap(names, str(path)), items)


def _read_label_studio_yolo(root: Path, image_dir: Path | None) -> LabelledExport:
    import json

    names = read_names_file(root / "classes.txt")
    notes = root / "notes.json"
    names_file = root / "classes.txt"
    if notes.exists():
        try:
            categories = json.loads(notes.read_text()).get("categories", [])
            from_notes = {int(c["id"]): str(c["name"]) for c in categories}
        except json.JSONDecodeError as exc:
            raise LabelError(f"{notes}, line {exc.lineno}: not valid JSON ({exc.msg})") from None
        except (KeyError, TypeError, ValueError, AttributeError):
            raise LabelError(f"{notes}: 'categories' must be a list of {{'id', 'name'}}") from None
        if from_notes != names:
            raise LabelError(f"{notes}: categories {from_notes} disagree with {names_file}: "
                             f"{names}; re-export from Label Studio")  # fmt: skip
    folder = root / "images"
    if image_dir is not None and not (folder.is_dir() and _images_in(folder)):
        folder = image_dir  # an export without the photos
    if not folder.is_dir():
        raise LabelError(f"{root}: no images/ folder; export with images or pass image_dir")
    items = [ExportItem(p, None, root / "labels" / f"{p.stem}.txt") for p in _images_in(folder)]
    return LabelledExport("label-studio-yolo", root, names, class_remap(names, str(names_file)),
                          items)  # fmt: skip


def _read_cvat_yolo(root: Path, image_dir: Path | None) -> LabelledExport:
    meta = read_obj_data(root / "obj.data") if (root / "obj.data").exists() else {}
    names_file = root / Path(meta.get("names", "obj.names")).name
    if not names_file.exists():
        raise LabelError(f"{root}: {names_file.name} not found; CVAT YOLO 1.1 writes obj.names")
    names = read_names_file(names_file)
    if "classes" in meta and meta["classes"] != str(len(names)):
        raise LabelError(f"{root / 'obj.data'}: classes = {meta['classes']}, but {names_file} "
                         f"lists {len(names)} names")  # fmt: skip
    items = []
    for key, split in (("train", "train"), ("valid", "val")):
        listing = root / Path(meta.get(key, f"{key}.txt")).name
        if not listing.exists():
            continue
        for number, line in enumerate(listing.read_text().splitlines(), start=1):
            if line.strip():
                image = _find_image(root, line, image_dir, f"{listing}, line {number}")
                relative = line.strip().replace("\\", "/").removeprefix("data/")
                label = (root / relative).with_suffix(".txt")
                items.append(ExportItem(image, split, label))
    if not items:  # no list: every obj_<subset>_data/ label (e.g. an annotations-only upload)
        for folder in sorted(root.glob("obj_*_data")):
            split = _SUBSET_NAMES.get(folder.name[4:-5], None)
            for label in sorted(folder.glob("*.txt")):
                image = _find_image(root, f"{folder.name}/{label.stem}.jpg", image_dir, str(label))
                items.append(ExportItem(image, split, label))
    if {i.split for i in items} == {"train"}:
        for item in items:  # CVAT's one default subset is not a split decision
            item.split = None
    return LabelledExport("cvat-yolo", root, names, class_remap(names, str(names_file)), items)


def _read_coco_export(root: Path, fmt: str, image_dir: Path | None) -> LabelledExport:
    if fmt == "label-studio-coco":
        files = [(root / "result.json", None)]
    elif fmt == "cvat-coco":  # one file per subset: instances_default.json, instances_train.json
        files = [(p, _SUBSET_NAMES.get(p.stem.removeprefix("instances_"), None))
                 for p in sorted((root / "annotations").glob("instances_*.json"))]  # fmt: skip
    else:
        files = [(p, None) for p in sorted(root.glob("*.json"))]
        if len(files) != 1:
            raise LabelError(f"{root}: expected one COCO *.json, found {[p.name for p in files]}")
    names, items = None, []
    for path, split in files:
        file_names, images = read_coco(path)
        if names is not None and file_names != names:
            raise LabelError(f"{path}: categories {file_names} differ from {files[0][0]}: {names}")
        names = file_names
        for image in images:  # file_name is relative to the export (LS: images/NAME)
            found = _find_image(root, image.file_name, image_dir, image.where)
            items.append(ExportItem(found, split, None, image.boxes_px, image.present,
                                    (image.width, image.height), image.where))  # fmt: skip
    remap = class_remap(names, f"{files[0][0]} (categories)")
    return LabelledExport(fmt, root, names, remap, items)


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
        return _read_ultralytics(root, image_dir)
    if fmt == "label-studio-yolo":
        return _read_label_studio_yolo(root, image_dir)
    if fmt == "cvat-yolo":
        return _read_cvat_yolo(root, image_dir)
    return _read_coco_export(root, fmt, image_dir)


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
    }
    write_data_yaml(out, {"source": str(source), "import": report})
    return report
