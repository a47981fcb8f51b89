"""cProfile of the evaluation's heavy stages, one trial at a time in one process, as text.

    .venv/bin/python benchmarks/profile_evaluation.py --stage vision_loop
    .venv/bin/python benchmarks/profile_evaluation.py --stage mujoco

Runs paper90 with the committed agent under the default reality: `vision_loop` in the
kinematic world with the field detector on field frames, `mujoco` in the MuJoCo world with the
MuJoCo detector; `workers=1`, so every call is in this process and in the profile (the
parallel runs spread the same calls over processes). Writes
`benchmarks/profiles/evaluation_<stage>_serial_<revision>.txt`: the 45 heaviest calls by
cumulative time, then by internal time, with the repository's and site-packages' paths cut
(the file holds no machine path), and the wall clock and the number of frames.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STAGES = {
    "vision_loop": ("kinematic", "results/detector-field.pt", {"style": "field"}),
    "mujoco": ("mujoco", "results/detector-mujoco.pt", {}),
}


def _revision() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout.strip()  # fmt: skip


def _cut_paths(text: str) -> str:
    site = next((p for p in sys.path if p.endswith("site-packages")), None)
    if site:
        text = text.replace(site, "<site-packages>")
    text = text.replace(os.path.dirname(os.__file__), "<stdlib>")
    return text.replace(str(ROOT) + os.sep, "")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=sorted(STAGES), required=True)
    p.add_argument("--lines", type=int, default=45)
    args = p.parse_args()
    from mowerlib.evaluate import run

    world, detector, options = STAGES[args.stage]
    os.chdir(ROOT)
    load = os.getloadavg()[0]
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    ev = run("paper90", world, "results/agent.pt", detector=detector, reality="default",
             workers=1, **options)  # fmt: skip
    profile.disable()
    wall = time.perf_counter() - t0
    frames = sum(int(r.steps) for r in ev.trials)
    out = io.StringIO()
    stats = pstats.Stats(profile, stream=out)
    stats.sort_stats("cumulative").print_stats(args.lines)
    stats.sort_stats("tottime").print_stats(args.lines)
    revision = _revision()
    head = (f"# cProfile of mowerlib.evaluate.run: paper90, {world} world, {detector}, default "
            f"reality, the committed agent, one trial at a time (workers=1), revision {revision}\n"
            f"# command: python benchmarks/profile_evaluation.py --stage {args.stage}\n"
            f"# wall {wall:.1f} s for {len(ev.trials)} trials and {frames} control periods "
            f"({1000 * wall / max(frames, 1):.1f} ms each, profiler overhead included); "
            f"load average (1 min) before {load:.1f}, after {os.getloadavg()[0]:.1f}\n\n")
    path = ROOT / "benchmarks" / "profiles" / f"evaluation_{args.stage}_serial_{revision}.txt"
    path.write_text(head + _cut_paths(out.getvalue()))
    print(f"wall {wall:.1f} s, {frames} periods; wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
