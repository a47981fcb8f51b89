"""What every export reader produces: the photos of an export, their splits and labels."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mowerlib.detect.labels import IMAGE_SUFFIXES, LabelError, read_label_file

__all__ = ["SUBSET_NAMES", "ExportItem", "LabelledExport", "images_in", "find_image"]

# a tool's subset name → our split (None: the one default subset of a flat export)
SUBSET_NAMES = {"train": "train", "training": "train", "default": None, "val": "val",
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
    unlabelled: int = 0  # tasks left out because nobody labelled them (Label Studio JSON)

    @property
    def has_splits(self) -> bool:
        return len({i.split for i in self.items} - {None}) >= 2


def images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)


def find_image(root: Path, relative: str, image_dir: Path | None, where: str) -> Path:
    """The photo an export names (`relative` to its root); `where` (file, line) goes in errors."""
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
