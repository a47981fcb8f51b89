"""Datasets made over worker processes are the datasets made one after another, byte for byte
(`mowerlib.detect.dataset.ensure_datasets`), and a failing one is reported after the rest."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import yaml

from mowerlib.detect.dataset import ensure_datasets

SPECS = {"field": ("field", 24, "field-24-s3", 3), "sim": ("sim", 16, "sim-16-s4", 4),
         "field_small": ("field", 8, "field-8-s5", 5)}  # fmt: skip


def _tree(root: Path) -> dict[str, str]:
    """Every file's sha256 by its path under `root`; data.yaml without its absolute path."""
    out = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        data = path.read_bytes()
        if path.name == "data.yaml":
            meta = yaml.safe_load(data)
            meta.pop("path")
            data = yaml.safe_dump(meta).encode()
        out[str(path.relative_to(root))] = hashlib.sha256(data).hexdigest()
    return out


def _specs(root: Path, extra: dict | None = None) -> dict:
    specs = {k: (style, n, root / name, seed) for k, (style, n, name, seed) in SPECS.items()}
    return {**specs, **(extra or {})}


def test_datasets_made_over_workers_equal_those_made_one_after_another(tmp_path):
    serial = ensure_datasets(_specs(tmp_path / "serial"), workers=1)
    assert serial == {name: True for name in SPECS}
    # a failing dataset among them: raised once the others have ended, which are complete
    bad = {"bad": ("bogus", 4, tmp_path / "pooled" / "bad", 0)}
    with pytest.raises(ValueError, match="style must be one of"):
        ensure_datasets(_specs(tmp_path / "pooled", bad), workers=2)
    for name, (_, n, folder, _) in SPECS.items():
        a, b = _tree(tmp_path / "serial" / folder), _tree(tmp_path / "pooled" / folder)
        assert len([k for k in a if k.startswith("images/")]) == n, name
        assert a == b, name
    again = ensure_datasets(_specs(tmp_path / "pooled"))  # all there: nothing made again
    assert again == {name: False for name in SPECS}


def test_ensure_datasets_refuses_a_shared_folder_and_no_workers(tmp_path):
    twice = {"a": ("sim", 4, tmp_path / "x", 0), "b": ("sim", 4, tmp_path / "x", 1)}
    with pytest.raises(ValueError, match="share a folder"):
        ensure_datasets(twice)
    with pytest.raises(ValueError, match="workers must be at least 1.*got 0"):
        ensure_datasets({"a": ("sim", 4, tmp_path / "y", 0)}, workers=0)
