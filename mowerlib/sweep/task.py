"""One task of a sweep: a (grid point, stage) pair, its final folder and its outcome."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["SweepTask", "point_id", "point_label"]


@dataclass
class SweepTask:
    """One (grid point, stage) of a sweep: where it writes, and how it went."""

    point_id: str
    point: dict
    stage: str
    final: Path
    record: dict | None = None  # finished or skipped
    error: str = ""
    status: str = "pending"  # finished | skipped | failed | not_run


def point_label(point: Mapping[str, Any], without: tuple[str, ...] = ()) -> str:
    """A grid point as text, its keys sorted (`factor=slip,level=0.1`), less `without`."""
    return ",".join(f"{k}={point[k]}" for k in sorted(point) if k not in without)


def point_id(point: Mapping[str, Any]) -> str:
    """A readable, stable folder name for a grid point (`seed=3`, or `factor=slip,level=0.1`)."""
    text = point_label(point)
    safe = "".join(c if c.isalnum() or c in "=,.-_" else "_" for c in text)[:80]
    return f"{safe}-{hashlib.sha1(text.encode()).hexdigest()[:6]}"
