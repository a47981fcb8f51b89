"""The sweep's spec: stages, grid, parameters, resources, retries, aggregate."""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mowerlib.sweep.aggregate import AGGREGATES
from mowerlib.sweep.task import point_id

__all__ = ["SweepSpec", "load_spec", "stage_params", "point_id", "PATH_PARAMS"]

# stage arguments that name a path; `<stage>_from_sweep` takes that one stage's file from
# another sweep than `from_sweep` (e.g. new agents beside the detectors they are judged with)
PATH_PARAMS = ("agent", "detector", "from_sweep", "agent_from_sweep", "detector_from_sweep")


@dataclass(frozen=True)
class SweepSpec:
    name: str
    stages: tuple[str, ...]
    grid: dict[str, list]
    params: dict[str, dict] = field(default_factory=dict)
    resources: dict[str, float] = field(default_factory=dict)
    max_retries: int = 2
    aggregate: str | None = None

    def __post_init__(self) -> None:
        from mowerlib.sweep.stages import STAGES

        unknown = [s for s in self.stages if s not in STAGES]
        if not self.stages or unknown:
            raise ValueError(f"sweep stages must be some of {sorted(STAGES)}, got "
                             f"{list(self.stages)}")  # fmt: skip
        for factor, levels in self.grid.items():
            if not isinstance(levels, list) or not levels:
                raise ValueError(f"grid.{factor} must be a non-empty list, got {levels!r}")
        if not all(isinstance(c, dict) for c in self.grid.get("cases", [])):
            raise ValueError("grid.cases must be a list of mappings (one grid point's values)")
        extra = sorted(set(self.params) - set(self.stages))
        if extra:
            raise ValueError(f"params for stages not in the sweep: {extra}")
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise ValueError(f"max_retries must be an integer ≥ 0, got {self.max_retries!r}")
        if self.aggregate is not None and self.aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {sorted(AGGREGATES)}, got "
                             f"{self.aggregate!r}")  # fmt: skip

    def points(self) -> list[dict]:
        """The cartesian product of the grid's factors; `cases` (a list of mappings, e.g.
        factor and level pairs whose levels differ per factor) multiplies it too."""
        factors = sorted(f for f in self.grid if f != "cases")
        base = [dict(zip(factors, combo, strict=True))
                for combo in itertools.product(*(self.grid[f] for f in factors))]  # fmt: skip
        cases = self.grid.get("cases") or [{}]
        return [{**case, **point} for case in cases for point in base]


def load_spec(path: str | Path) -> SweepSpec:
    """A spec from YAML (`.yaml`/`.yml`) or JSON; errors name the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep spec {path} does not exist")
    text = path.read_text()
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:
        raise ValueError(f"sweep spec {path} does not parse: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"sweep spec {path} must be a mapping, got {type(data).__name__}")
    known = {"name", "stages", "grid", "params", "resources", "max_retries", "aggregate"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"sweep spec {path}: unknown keys {unknown}; known: {sorted(known)}")
    params = {stage: dict(p or {}) for stage, p in (data.get("params") or {}).items()}
    for p in params.values():  # files named relative to where the sweep is started
        for key in PATH_PARAMS:
            value = p.get(key)  # "none" (no detector: perfect readings) names no file
            if isinstance(value, str) and value != "none" and not Path(value).is_absolute():
                p[key] = str(Path.cwd() / p[key])
    data["params"] = params
    try:
        return SweepSpec(name=str(data.get("name", path.stem)),
                         stages=tuple(data.get("stages") or ()), grid=dict(data.get("grid") or {}),
                         params=dict(data.get("params") or {}),
                         resources=dict(data.get("resources") or {}),
                         max_retries=data.get("max_retries", 2),
                         aggregate=data.get("aggregate"))  # fmt: skip
    except ValueError as exc:
        raise ValueError(f"sweep spec {path}: {exc}") from None


def stage_params(spec: SweepSpec, point: Mapping[str, Any], stage: str) -> dict:
    """`params.<stage>` with the point's `<stage>.<name>` factors on top: a grid can vary
    any argument of a stage (`evaluate.protocol: [paper90, random]`)."""
    prefix = f"{stage}."
    return {**spec.params.get(stage, {}),
            **{k[len(prefix):]: v for k, v in point.items() if k.startswith(prefix)}}
