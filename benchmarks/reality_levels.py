"""The DDQN through the vision loop at other reality levels than the default (reported, not
for choosing anything): the committed agent and field detector on the paper90 grid, as
`mowerlib evaluate --reality FILE` runs them (the loop told the latency, run seed 0).

    python benchmarks/reality_levels.py --json results/benchmarks/reality_levels.json

Levels: no latency; two control periods of latency; twice the default's gain error, noise,
slip, camera mounting error and image noise; `ideal`; and `default` for reference. Per
level: success, Table I and the ends of the trials, beside the paper's Table I.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mowerlib.reality import REALITY_PRESETS
from mowerlib.report import PAPER_TABLE1, within_paper
from mowerlib.results import write_json_atomic

DEFAULT = REALITY_PRESETS["default"]
TWICE = ("gain_error", "velocity_noise", "heading_rate_noise", "camera_lateral_error_m",
         "camera_yaw_error_deg", "image_noise_sigma")  # fmt: skip
LEVELS = {
    "default": DEFAULT,
    "no latency": dataclasses.replace(DEFAULT, latency_steps=0),
    "two periods of latency": dataclasses.replace(DEFAULT, latency_steps=2),
    "twice the noise, slip, gain and mounting errors": dataclasses.replace(
        DEFAULT, **{name: 2 * getattr(DEFAULT, name) for name in TWICE}),
    "ideal": REALITY_PRESETS["ideal"],
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agent", default="results/agent.pt")
    parser.add_argument("--detector", default="results/detector-field.pt")
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), choices=list(LEVELS))
    parser.add_argument("--json", required=True)
    args = parser.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.levels:
            reality = Path(tmp) / "reality.json"
            reality.write_text(json.dumps(dataclasses.asdict(LEVELS[name])))
            out = Path(tmp) / name.replace(" ", "_")
            command = [sys.executable, "-m", "mowerlib.cli", "evaluate", "--agent", args.agent,
                       "--detector", args.detector, "--style", "field", "--reality",
                       str(reality), "--protocol", "paper90", "--out", str(out)]  # fmt: skip
            t0 = time.perf_counter()
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
            summary = json.loads((out / "summary.json").read_text())
            rows[name] = {"reality": dataclasses.asdict(LEVELS[name]),
                          "success_rate": summary["success_rate"],
                          "n_trials": summary["n_trials"], "ends": summary["ends"],
                          "table1": summary["table1"],
                          "within_paper": within_paper(summary["table1"]),
                          "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
            t = summary["table1"]
            print(f"{name:>48}: {summary['n_success']}/{summary['n_trials']} docked; max "
                  f"{t['max_abs']['x_cm']:.2f} cm / {t['max_abs']['y_cm']:.2f} cm / "
                  f"{t['max_abs']['theta_deg']:.2f}°, MAE {t['mae']['x_cm']:.2f} / "
                  f"{t['mae']['y_cm']:.2f} / {t['mae']['theta_deg']:.2f}°", flush=True)
            write_json_atomic(args.json, {  # after every level: a cut-short run keeps it
                "command": "python benchmarks/reality_levels.py " + " ".join(sys.argv[1:]),
                "agent": args.agent, "detector": args.detector, "protocol": "paper90",
                "seed": 0, "paper": PAPER_TABLE1, "levels": rows})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
