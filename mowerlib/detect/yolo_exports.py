"""Readers of the YOLO-text exports: Ultralytics (`data.yaml`), Label Studio YOLO
(`classes.txt`, `notes.json`, flat `images/` and `labels/`) and CVAT YOLO 1.1 (`obj.names`,
`obj.data`, `train.txt`, `obj_<subset>_data/`). Labels are read later, once each image's size
is known (`ExportItem.labels`)."""

from __future__ import annotations

from pathlib import Path

from mowerlib.detect.export_items import (
    SUBSET_NAMES,
    ExportItem,
    LabelledExport,
    find_image,
    images_in,
)
from mowerlib.detect.labels import SPLITS, LabelError, class_remap, read_names_file, read_obj_data

__all__ = ["read_ultralytics", "read_label_studio_yolo", "read_cvat_yolo"]


def read_ultralytics(root: Path, image_dir: Path | None) -> LabelledExport:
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
                images = [find_image(base, line, image_dir, f"{where}, line {n}")
                          for n, line in enumerate(lines, 1) if line.strip()]  # fmt: skip
            elif where.is_dir():
                images = images_in(where)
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


def read_label_studio_yolo(root: Path, image_dir: Path | None) -> LabelledExport:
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
    if image_dir is not None and not (folder.is_dir() and images_in(folder)):
        folder = image_dir  # an export without the photos
    if not folder.is_dir():
        raise LabelError(f"{root}: no images/ folder; export with images or pass image_dir")
    items = [ExportItem(p, None, root / "labels" / f"{p.stem}.txt") for p in images_in(folder)]
    return LabelledExport("label-studio-yolo", root, names, class_remap(names, str(names_file)),
                          items)  # fmt: skip


def read_cvat_yolo(root: Path, image_dir: Path | None) -> LabelledExport:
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
                image = find_image(root, line, image_dir, f"{listing}, line {number}")
                relative = line.strip().replace("\\", "/").removeprefix("data/")
                label = (root / relative).with_suffix(".txt")
                items.append(ExportItem(image, split, label))
    if not items:  # no list: every obj_<subset>_data/ label (e.g. an annotations-only upload)
        for folder in sorted(root.glob("obj_*_data")):
            split = SUBSET_NAMES.get(folder.name[4:-5], None)
            for label in sorted(folder.glob("*.txt")):
                image = find_image(root, f"{folder.name}/{label.stem}.jpg", image_dir, str(label))
                items.append(ExportItem(image, split, label))
    if {i.split for i in items} == {"train"}:
        for item in items:  # CVAT's one default subset is not a split decision
            item.split = None
    return LabelledExport("cvat-yolo", root, names, class_remap(names, str(names_file)), items)
