"""Camera calibration end to end: a camera installed off (+5 cm height, +2° pitch, +1° yaw,
+1 cm lateral, 60° diagonal field of view), calibrated from 20 rendered field-style frames
per marked pose through the field detector, then the 90 trials with the field detector in
the loop under the default reality: the nominal camera, the installed one unknown to the
software, the installed one with its camera file.

    python benchmarks/calibration.py --json results/benchmarks/calibration.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mowerlib.results import write_json_atomic

INSTALL = {"camera_height_m": 0.85, "camera_pitch_deg": 22.0, "camera_yaw_deg": 1.0,
           "camera_x_m": 0.01, "diagonal_fov_deg": 60.0}  # fmt: skip


def mowerlib(*argv) -> None:
    run = subprocess.run([sys.executable, "-m", "mowerlib.cli", *map(str, argv)],
                         capture_output=True, text=True)  # fmt: skip
    if run.returncode not in (0, 1):
        raise RuntimeError(run.stderr[-2000:])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", default="results/benchmarks/calibration.json")
    parser.add_argument("--agent", default="results/agent.pt")
    parser.add_argument("--detector", default="results/detector-field.pt")
    args = parser.parse_args()
    record: dict = {"install": INSTALL, "command": "python benchmarks/calibration.py " +
                    " ".join(sys.argv[1:])}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "install.json").write_text(json.dumps(INSTALL))
        t0 = time.perf_counter()
        mowerlib("calibrate", "--render-install", tmp / "install.json", "--out",
                 tmp / "camera.json", "--detector", args.detector, "--frames", 20)
        record["calibrate_s"] = round(time.perf_counter() - t0, 1)
        cam = json.loads((tmp / "camera.json").read_text())
        record["camera_file"] = cam
        record["errors"] = {k: cam["camera"][k] - INSTALL.get(k, 0.0) for k in cam["camera"]
                            if k in INSTALL or k == "camera_roll_deg"}  # fmt: skip
        runs = {"nominal": [], "installed_unknown": ["--install", tmp / "install.json"],
                "installed_calibrated": ["--install", tmp / "install.json", "--camera-file",
                                         tmp / "camera.json"]}  # fmt: skip
        for name, extra in runs.items():
            out = tmp / name
            mowerlib("evaluate", "--agent", args.agent, "--detector", args.detector,
                     "--reality", "default", "--protocol", "paper90", "--out", out, *extra)
            s = json.loads((out / "summary.json").read_text())
            record[name] = {"success_rate": s["success_rate"], "n_trials": s["n_trials"],
                            "table1": s["table1"]}  # fmt: skip
            print(name, s["success_rate"], json.dumps(s["table1"]["mae"]), flush=True)
    nominal, calibrated = record["nominal"]["table1"], record["installed_calibrated"]["table1"]
    record["calibrated_within_1_25x_of_nominal"] = all(
        calibrated[r][c] <= 1.25 * nominal[r][c] for r in nominal for c in nominal[r])
    write_json_atomic(args.json, record)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
