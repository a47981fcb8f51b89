"""Detectors by the light of day: test sets lit in daytime and at dusk (an unseen seed).

    python benchmarks/daylight_detector.py \
        --detector "whole-day light=results/detector-field.pt" \
        --detector "daytime light only=/tmp/detector-field-before-daylight.pt" \
        --json results/benchmarks/daylight_detector.json

    python benchmarks/daylight_detector.py --style mujoco --seed 4243 \
        --detector "whole-day light=results/detector-mujoco.pt" \
        --detector "daytime light only=/tmp/detector-mujoco-before-daylight.pt" \
        --json results/benchmarks/daylight_detector_mujoco.json

Each test set is `mowerlib dataset --style STYLE --light LIGHT` with `--n` images from
`--seed` (not a training seed); its test split, all of it, is scored by
`mowerlib.detect.metrics.evaluate_detector`: mAP@0.5, miss rate, median center error.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from mowerlib.detect.dataset import make_dataset
from mowerlib.detect.infer import MarkerDetector
from mowerlib.detect.labels import load_split
from mowerlib.detect.metrics import evaluate_detector
from mowerlib.results import write_json_atomic


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--detector", action="append", required=True,
                        help="LABEL=WEIGHTS, one per detector")  # fmt: skip
    parser.add_argument("--lights", nargs="+", default=["daytime", "dusk"])
    parser.add_argument("--style", choices=["field", "mujoco"], default="field")
    parser.add_argument("--n", type=int, default=600)
    parser.add_argument("--seed", type=int, default=4242)
    parser.add_argument("--json", required=True)
    args = parser.parse_args()
    detectors = {}
    for item in args.detector:
        label, sep, weights = item.partition("=")
        if not sep or not Path(weights).is_file():
            parser.error(f"--detector must be LABEL=WEIGHTS with an existing file, got {item!r}")
        detectors[label] = weights
    figures: dict = {}
    with tempfile.TemporaryDirectory(prefix="daylight-") as tmp:
        for light in args.lights:
            data = Path(tmp) / light
            if args.style == "mujoco":
                from mowerlib.world.mujoco.dataset import make_mujoco_dataset

                make_mujoco_dataset(args.n, data, args.seed, progress=False, light=light)
            else:
                make_dataset("field", args.n, data, args.seed, progress=False, light=light)
            test = load_split(data, "all")
            for label, weights in detectors.items():
                m = evaluate_detector(MarkerDetector.load(weights), test)
                figures.setdefault(label, {})[light] = {
                    "map50": m["map50"], "miss_rate": m["miss_rate"],
                    "median_center_error_px": m["center_error_px"]["median"],
                    "n_images": m["n_images"]}  # fmt: skip
                print(f"{label:>28} on {light:>8}: mAP@0.5 {m['map50']:.3f}, miss rate "
                      f"{m['miss_rate']:.3f}, median center error "
                      f"{m['center_error_px']['median']:.2f} px", flush=True)
    write_json_atomic(args.json, {"command": "python benchmarks/daylight_detector.py "
                                  + " ".join(sys.argv[1:]), "style": args.style,
                                  "detectors": detectors,
                                  "n": args.n, "seed": args.seed, "figures": figures})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
