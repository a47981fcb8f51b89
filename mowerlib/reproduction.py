"""`mowerlib reproduce --check`: the regenerated figures against the committed records, each
within a tolerance band taken from the multi-seed spread (`results/multiseed/summary.json`).

The band of a figure is the 99 % prediction interval for one more seed, from the values of
the n seeds of the multi-seed sweep: mean ± t(0.995, n − 1) · sd · √(1 + 1/n) (sd with
ddof = 1), widened to at least one unit of the figure's resolution on each side (one trial
of 90 for a rate; 0.001 for a table cell, its printed precision) and clipped to the figure's
range. A reproduction on another machine is another draw of the same pipeline: CPU kernels
differ, so the same seed need not give the same bits, and the seeds' spread says how far
it may land.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["CHECKS", "Check", "FLOATING_POINT_PINS", "current_pins", "pin_floating_point",
           "machine_record", "snapshot_records", "check_reproduction", "format_checks",
           "add_reproduce_arguments", "main_reproduce"]

_ROWS = ("max_abs", "mae", "rmse")
_COLS = ("x_cm", "y_cm", "theta_deg")


@dataclass(frozen=True)
class Check:
    """A figure of a notebook's record, and where the multi-seed summary keeps its spread."""

    name: str
    record: str  # the record file under results/
    path: tuple[str, ...]  # keys into the record
    spread: tuple[str, ...]  # keys into the multi-seed summary: the per-seed values
    resolution: float  # the smallest meaningful difference (one trial, the printed digits)
    upper: float = math.inf  # the figure's range is [0, upper]


def _table_checks(label: str, record: str, prefix: tuple[str, ...],
                  spread: tuple[str, ...]) -> list[Check]:  # fmt: skip
    return [Check(f"{label}: {row} {col}", record, (*prefix, row, col),
                  (*spread, "table1", row, col, "values"), 0.001)
            for row in _ROWS for col in _COLS]  # fmt: skip


CHECKS: tuple[Check, ...] = (
    Check("field detector mAP@0.5", "01_labeling_and_detector.json",
          ("metrics", "field detector, field test", "map50"), ("detector", "map50"), 0.001, 1.0),
    Check("perfect readings: success", "02_curriculum_training.json",
          ("paper90_perfect", "success_rate"), ("perfect", "success", "per_seed"), 1 / 90, 1.0),
    *_table_checks("perfect readings", "02_curriculum_training.json", ("paper90_perfect",
                   "table1"), ("perfect",)),
    Check("vision loop: success", "03_hardware_evaluation.json", ("success_rate",),
          ("success", "per_seed"), 1 / 90, 1.0),
    *_table_checks("vision loop", "03_hardware_evaluation.json", ("table1",), ()),
)  # fmt: skip
"""The figures checked: those the multi-seed sweep spreads (the field detector, the agent
with perfect readings, and the full vision loop under the default reality, each on the 90
paper trials). Notebook 00's benchmark, notebook 03's robustness and docking figures and
notebook 04's MuJoCo tables have no multi-seed spread yet and are not checked."""


def _get(tree: Mapping, keys: Sequence[str], what: str):
    node = tree
    for i, key in enumerate(keys):
        if not isinstance(node, Mapping) or key not in node:
            raise KeyError(f"{what} has no {'.'.join(keys[: i + 1])!r}")
        node = node[key]
    return node


def band(values: Sequence[float], resolution: float, upper: float = math.inf) -> tuple:
    """The 99 % prediction interval for one more seed from `values` (see the module)."""
    from scipy import stats

    n = len(values)
    if n < 2:
        raise ValueError(f"a band needs the values of at least 2 seeds, got {n}")
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = max(float(stats.t.ppf(0.995, n - 1)) * sd * math.sqrt(1 + 1 / n), resolution)
    return max(0.0, mean - half), min(upper, mean + half)


def snapshot_records(results: Path) -> dict[str, dict]:
    """The committed records the checks read, loaded before a reproduction overwrites them."""
    out = {}
    for name in sorted({c.record for c in CHECKS}):
        path = Path(results) / name
        if not path.is_file():
            raise FileNotFoundError(f"no committed record {path} to check the reproduction "
                                    "against (a clean clone has it)")  # fmt: skip
        out[name] = json.loads(path.read_text())
    return out


def check_reproduction(committed: Mapping[str, Mapping], reproduced: Mapping[str, Mapping],
                       spread: Mapping) -> list[dict]:  # fmt: skip
    """One row per check of a record in `reproduced`: figure, committed, reproduced, band
    (low, high), ok."""
    rows = []
    for c in (c for c in CHECKS if c.record in reproduced):
        values = [float(v) for v in _get(spread, c.spread, "the multi-seed summary")]
        low, high = band(values, c.resolution, c.upper)
        new = float(_get(reproduced[c.record], c.path, f"the reproduced {c.record}"))
        old = float(_get(committed[c.record], c.path, f"the committed {c.record}"))
        rows.append({"figure": c.name, "committed": old, "reproduced": new,
                     "band": (low, high), "ok": low <= new <= high})  # fmt: skip
    return rows


def format_checks(rows: Sequence[Mapping]) -> str:
    width = max(len(r["figure"]) for r in rows)
    lines = [f"{'figure':<{width}}  {'committed':>10}  {'reproduced':>10}  "
             f"{'band':>19}  ok"]  # fmt: skip
    for r in rows:
        low, high = r["band"]
        lines.append(f"{r['figure']:<{width}}  {r['committed']:>10.3f}  {r['reproduced']:>10.3f}"
                     f"  [{low:>7.3f}, {high:>7.3f}]  {'yes' if r['ok'] else 'NO'}")  # fmt: skip
    bad = sum(not r["ok"] for r in rows)
    lines.append(f"{len(rows) - bad} of {len(rows)} figures inside their bands")
    return "\n".join(lines)


FLOATING_POINT_PINS = {
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's CPU kernels: AVX2 (x86-64 servers since 2013)
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility: the AVX2 code path
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN's convolutions: no AVX-512 kernels
    "OMP_NUM_THREADS": "2",  # a thread count changes the order of sums
    "MKL_NUM_THREADS": "2",
    # OpenCV's own dispatch (the renderers' warps, resizes, colour conversions, JPEG): without
    # it a CPU with AVX-512 renders other field frames, hence trains another field detector
    # (epoch-1 loss 9.78693 against 9.78851 on an AVX-512 EPYC); its build dispatches these
    # three above AVX2 (`cv2.getCPUFeaturesLine()`, opencv-python-headless 5.1.0.95)
    "OPENCV_CPU_DISABLE": "AVX512-SKX,AVX512-CLX,AVX_VNNI",
}
"""What decides the floating-point path of a reproduction, pinned to a level every x86-64 CPU
of the last decade has, so weights come out the same byte for byte on another such machine."""


def current_pins(environ=os.environ) -> dict[str, str | None]:
    """This process's values of FLOATING_POINT_PINS (None: not set)."""
    return {name: environ.get(name) for name in FLOATING_POINT_PINS}


def pin_floating_point(environ=os.environ) -> dict[str, str]:
    """Set FLOATING_POINT_PINS in `environ` (the notebook kernels inherit it); returns them."""
    environ.update(FLOATING_POINT_PINS)
    return dict(FLOATING_POINT_PINS)


def machine_record() -> dict:
    """The CPU and the floating-point path a kernel started now gets (read in a fresh
    interpreter, so the pins in this process's environment are the ones that count)."""
    model = "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    probe = ("import json, cv2, torch; print(json.dumps({'capability': "
             "torch.backends.cpu.get_cpu_capability(), 'threads': torch.get_num_threads(), "
             "'torch': torch.__version__, 'opencv_dispatch': cv2.getCPUFeaturesLine()}))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True)  # fmt: skip
    torch_info = json.loads(out.stdout.strip().splitlines()[-1])
    return {"cpu_model": model, "logical_cpus": os.cpu_count(), "torch": torch_info,
            "pins": current_pins()}  # fmt: skip


def add_reproduce_arguments(rep) -> None:
    """The arguments of `mowerlib reproduce`."""
    rep.add_argument("--smoke", action="store_true", help="small parameters (minutes)")
    rep.add_argument("--results", default=None, help="results directory (default: results/)")
    rep.add_argument("--executed", default=None, help="where executed notebooks go")
    rep.add_argument("--only", nargs="*", help="notebook names or stems to run")
    rep.add_argument("--check", action="store_true",
                     help="compare the regenerated figures with the committed records, within "
                          "bands from the multi-seed spread; exit 1 when one is outside")
    rep.add_argument("--no-pin", action="store_true",
                     help="keep this machine's own floating-point path (AVX-512 where present) "
                          "instead of FLOATING_POINT_PINS: faster, but other weights than the "
                          "committed ones")  # fmt: skip
    rep.add_argument("--multiseed", default=None,
                     help="the multi-seed sweep's summary, the bands (default: "
                          "results/multiseed/summary.json)")


def main_reproduce(args) -> int:
    """`mowerlib reproduce`: notebooks 00-04 with papermill, with `--check` the figures
    against their bands."""
    from mowerlib.notebooks import NOTEBOOKS, run_notebook
    from mowerlib.results import PROJECT_ROOT, results_dir, write_json_atomic

    default = PROJECT_ROOT / "results" / ("smoke" if args.smoke else "")
    results = results_dir(args.results or default)  # a smoke run never overwrites results/
    executed = Path(args.executed) if args.executed else results / "notebooks"
    wanted = set(args.only or [])
    unknown = wanted - {s.stem for s in NOTEBOOKS} - {s.name for s in NOTEBOOKS}
    if unknown:
        raise ValueError(
            f"unknown notebooks {sorted(unknown)}; known: {[s.stem for s in NOTEBOOKS]}"
        )
    committed = spread = None
    if args.check:
        if args.smoke:
            raise ValueError("--check compares a full reproduction with the committed records "
                             "and the multi-seed spread; --smoke runs small parameters: drop "
                             "one of them")  # fmt: skip
        spread_path = Path(args.multiseed or PROJECT_ROOT / "results" / "multiseed" /
                           "summary.json")
        if not spread_path.is_file():
            raise FileNotFoundError(f"--check needs the multi-seed spread {spread_path}: run "
                                    "`mowerlib sweep sweeps/multiseed.yaml --out "
                                    "results/multiseed`, or give --multiseed")  # fmt: skip
        spread = json.loads(spread_path.read_text())
        committed = snapshot_records(PROJECT_ROOT / "results")  # before they are rewritten
    if not args.no_pin:
        pin_floating_point()
    machine = machine_record()
    print(f"{machine['cpu_model']}: torch {machine['torch']['torch']} on "
          f"{machine['torch']['capability']} kernels, {machine['torch']['threads']} threads",
          flush=True)  # fmt: skip
    t0 = time.perf_counter()
    timing = {}
    ran = []
    for spec in NOTEBOOKS:
        if wanted and spec.stem not in wanted and spec.name not in wanted:
            continue
        ran.append(f"{spec.stem}.json")
        print(f"running {spec.name}{' (smoke)' if args.smoke else ''} ...", flush=True)
        record = run_notebook(spec, results, executed, smoke=args.smoke)
        timing[spec.stem] = record["_wall_clock_s"]
        print(f"  done in {record['_wall_clock_s']:.1f} s → {results / (spec.stem + '.json')}")
    total = time.perf_counter() - t0
    if not wanted:
        timing_record = {"smoke": args.smoke, "notebooks_s": timing, "total_s": total,
                         "machine": machine}  # fmt: skip
        write_json_atomic(results / "reproduce_timing.json", timing_record)
    print(f"reproduction finished in {total:.1f} s; executed notebooks in {executed}")
    if args.check:
        reproduced = {n: json.loads((results / n).read_text()) for n in committed if n in ran}
        rows = check_reproduction(committed, reproduced, spread)
        print(format_checks(rows))
        write_json_atomic(results / "reproduce_check.json",
                          {"multiseed": str(spread_path), "checks": rows})  # fmt: skip
        return 0 if all(r["ok"] for r in rows) else 1
    return 0
