"""MuJoCo world throughput on this machine (issue 10's benchmark, not a timed test).

- render frames/s of the station camera at 320×180 (RGB with the shadowed sun, as the
  trials render), and of the 2× segmentation render the labels come from;
- the physics real-time factor on one core: simulated seconds per CPU second (and per wall
  second) of the plant driving, PI speed loops included, on flat and on 1 cm bumps;
- with `--trials DIR...`: the wall clock of evaluation runs (their world.json).

    MUJOCO_GL=egl .venv/bin/python benchmarks/mujoco_world.py --json results/mujoco/bench.json \
        --trials results/mujoco/eval-flat results/mujoco/eval-bumpy results/mujoco/eval-p
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from mowerlib.results import PROJECT_ROOT, write_json_atomic  # noqa: E402
from mowerlib.world.mujoco import (  # noqa: E402
    MujocoMower,
    MujocoWorldConfig,
    StationCamera,
    build_model,
)


def _timed(fn, n: int) -> tuple[float, float]:
    """(per second of wall clock, per second of this process's CPU) for n calls."""
    fn()  # warm up (first frame compiles shaders, uploads textures)
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - wall), n / (time.process_time() - cpu)


def render_fps(n: int) -> dict:
    scene = build_model()
    camera = StationCamera(scene)
    mower = MujocoMower((0.1, 0.2, 0.3), scene)
    rgb_wall, rgb_cpu = _timed(lambda: camera.rgb(mower.data), n)
    seg_wall, seg_cpu = _timed(lambda: camera.labels(mower.data), n)
    camera.close()
    return {"rgb_320x180_fps_wall": rgb_wall, "rgb_320x180_fps_cpu": rgb_cpu,
            "labels_640x360_fps_wall": seg_wall, "labels_640x360_fps_cpu": seg_cpu}  # fmt: skip


def physics_rtf(seconds: float, bumps_m: float) -> dict:
    mower = MujocoMower(
        (0.0, -0.2, 0.0), build_model(world=MujocoWorldConfig(bumps_amplitude_m=bumps_m))
    )
    wall, cpu = time.perf_counter(), time.process_time()
    mower.run(0.1, 0.2, seconds)
    return {"real_time_factor_wall": seconds / (time.perf_counter() - wall),
            "real_time_factor_cpu": seconds / (time.process_time() - cpu)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--sim-seconds", type=float, default=60.0)
    parser.add_argument("--trials", nargs="*", default=[], help="evaluation folders")
    parser.add_argument("--json", default=str(PROJECT_ROOT / "results/mujoco/bench.json"))
    args = parser.parse_args()
    load = os.getloadavg()
    out = {
        "render": render_fps(args.frames),
        "physics_flat": physics_rtf(args.sim_seconds, 0.0),
        "physics_bumps_1cm": physics_rtf(args.sim_seconds, 0.01),
        "trials": {},
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_at_start": load,
            "load_average_at_end": os.getloadavg(),
            "mujoco_gl": os.environ.get("MUJOCO_GL"),
        },  # fmt: skip
    }
    for folder in args.trials:
        world = json.loads((Path(folder) / "world.json").read_text())
        keys = ("n_trials", "wall_s", "cpu_s")
        out["trials"][Path(folder).name] = {k: world.get(k) for k in keys}
    write_json_atomic(args.json, out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
