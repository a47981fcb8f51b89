"""Proposed boxes written as labelling tools open them, for a person to review and correct.

- Label Studio: a task list to import (`label_studio_tasks.json`), each task holding the
  proposals as `predictions` with per-box and per-task scores (Label Studio's pre-annotation
  format: boxes in percent of the image), and the labelling config (`label_studio_config.xml`)
  that names the classes and the `from_name`/`to_name` the predictions refer to.
- CVAT: a "YOLO 1.1" export (`obj.names`, `obj.data`, `train.txt`, `obj_train_data/NAME.txt`,
  optionally with the photos) and its zip, which CVAT's "Upload annotations" takes for a task
  made from the same photos (CVAT matches label files to images by name).

After review, export from the tool (Label Studio "YOLO", CVAT "YOLO 1.1", or either tool's
COCO) and bring it in with `mowerlib.detect.exports.import_export`.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np

from mowerlib.detect.labels import write_label_file
from mowerlib.geometry import MARKER_NAMES

__all__ = [
    "LABEL_STUDIO_FROM_NAME",
    "LABEL_STUDIO_TO_NAME",
    "label_studio_config",
    "label_studio_task",
    "write_label_studio_tasks",
    "write_cvat_yolo",
]

LABEL_STUDIO_FROM_NAME = "label"  # the RectangleLabels tag of the config
LABEL_STUDIO_TO_NAME = "image"  # the Image tag of the config
LABEL_STUDIO_COLORS = ("#00E6FF", "#FF00FF")  # the review sheet's cyan and magenta


def label_studio_config() -> str:
    """The labelling config for a Label Studio project of the two markers."""
    pairs = zip(MARKER_NAMES, LABEL_STUDIO_COLORS, strict=True)
    labels = "\n".join(f'    <Label value="{name}" background="{color}"/>' for name, color in pairs)
    return (
        "<View>\n"
        f'  <Image name="{LABEL_STUDIO_TO_NAME}" value="$image" zoom="true"/>\n'
        f'  <RectangleLabels name="{LABEL_STUDIO_FROM_NAME}" toName="{LABEL_STUDIO_TO_NAME}">\n'
        f"{labels}\n"
        "  </RectangleLabels>\n"
        "</View>\n"
    )


def label_studio_task(
    image_url: str,
    size: tuple[int, int],
    boxes_px: np.ndarray,
    found: np.ndarray,
    scores: np.ndarray | None,
    model_version: str,
    task_key: str,
) -> dict:
    """One Label Studio task with the proposals as a prediction; boxes (2, 4) photo pixels."""
    w, h = size
    results = []
    for k in np.flatnonzero(found):
        x0, y0, x1, y1 = (float(v) for v in boxes_px[k])
        result = {
            "id": f"{task_key}-{MARKER_NAMES[k]}",
            "from_name": LABEL_STUDIO_FROM_NAME,
            "to_name": LABEL_STUDIO_TO_NAME,
            "type": "rectanglelabels",
            "original_width": int(w),
            "original_height": int(h),
            "image_rotation": 0,
            "value": {
                "x": 100 * x0 / w,
                "y": 100 * y0 / h,
                "width": 100 * (x1 - x0) / w,
                "height": 100 * (y1 - y0) / h,
                "rotation": 0,
                "rectanglelabels": [MARKER_NAMES[k]],
            },  # fmt: skip
        }
        if scores is not None and np.isfinite(scores[k]):
            result["score"] = float(scores[k])
        results.append(result)
    prediction = {"model_version": model_version, "result": results}
    known = [r["score"] for r in results if "score" in r]
    if known:  # the weakest box: Label Studio can sort tasks by it to review doubtful ones first
        prediction["score"] = float(min(known))
    return {"data": {"image": image_url}, "predictions": [prediction]}


def write_label_studio_tasks(
    path: str | Path,
    images: list[Path],
    sizes: list[tuple[int, int]],
    boxes_px: np.ndarray,
    found: np.ndarray,
    scores: np.ndarray | None,
    model_version: str,
    image_root_url: str = "/data/local-files/?d=",
    document_root: str | Path | None = None,
) -> Path:
    """The task list to import into Label Studio, and its config beside it.

    Each image's URL is `image_root_url` + its path relative to `document_root` (Label
    Studio's LABEL_STUDIO_LOCAL_FILES_DOCUMENT_ROOT; default: the parent of the photo folder),
    so the tasks find photos served by Label Studio's local storage.
    """
    path = Path(path)
    root = Path(document_root) if document_root is not None else Path(images[0]).parent.parent
    tasks = []
    for i, image in enumerate(images):
        if not Path(image).resolve().is_relative_to(root.resolve()):
            raise ValueError(f"{image} is not under the document root {root}: Label Studio's "
                             "local storage serves only files below its document root")  # fmt: skip
        relative = Path(image).resolve().relative_to(root.resolve()).as_posix()
        tasks.append(label_studio_task(image_root_url + relative, sizes[i], boxes_px[i], found[i],
                                       None if scores is None else scores[i], model_version,
                                       Path(image).stem))  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(tasks, indent=2))
    (path.parent / "label_studio_config.xml").write_text(label_studio_config())
    return path


def write_cvat_yolo(
    out: str | Path,
    images: list[Path],
    sizes: list[tuple[int, int]],
    boxes_px: np.ndarray,
    found: np.ndarray,
    with_images: bool = True,
) -> Path:
    """A CVAT "YOLO 1.1" export of the proposals at `out`, and `out`.zip; returns the zip."""
    out = Path(out)
    data = out / "obj_train_data"
    data.mkdir(parents=True, exist_ok=True)
    (out / "obj.names").write_text("".join(f"{name}\n" for name in MARKER_NAMES))
    (out / "obj.data").write_text(f"classes = {len(MARKER_NAMES)}\nnames = obj.names\n"
                                  "train = train.txt\nbackup = backup/\n")  # fmt: skip
    listing = []
    for i, image in enumerate(images):
        image = Path(image)
        write_label_file(data / f"{image.stem}.txt", boxes_px[i], found[i], sizes[i])
        if with_images:
            shutil.copy2(image, data / image.name)
        listing.append(f"obj_train_data/{image.name}\n")  # as docs.cvat.ai lays it out
    (out / "train.txt").write_text("".join(listing))
    archive = out.parent / f"{out.name}.zip"  # not with_suffix: "yolo_1.1" has a dot
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for file in sorted(out.rglob("*")):
            if file.is_file():
                zf.write(file, file.relative_to(out).as_posix())
    return archive
