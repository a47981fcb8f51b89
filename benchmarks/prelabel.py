"""Pre-label quality on held-out field-style photos at the webcam's 1280×720 (issue 17).

300 field-style frames are rendered at 1280×720 from a seed no training set uses (its own
texture bank and scenes), written as JPEG photos, and pre-labelled through the same path a
user's photos take (`propose_photos`: read the file, fit it onto the detector's 320×180
image, propose, map the boxes back to photo pixels): by the trained field detector
(`results/detector-field.pt`) and by the colour pre-labeller. A proposal counts when its box
center is within 2 px at 320×180 (8 px in the photo) of the true center, over the photos
where that marker is visible (a marker not proposed counts as a miss).

Target: the detector within 2 px on ≥ 90 % of photos, for the stop button and for the logo.

    .venv/bin/python benchmarks/prelabel.py --json results/benchmarks/prelabel.json
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

from mowerlib.detect.dataset import make_field_photos
from mowerlib.detect.prelabel import propose_photos, score_proposals
from mowerlib.results import PROJECT_ROOT, write_json_atomic

TARGET_RATE = 0.90
WITHIN_PX = 2.0  # at the detector's 320×180
HELD_OUT_SEED = 17_000  # training sets use seeds 0 (train) and 1000 (test)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED)
    parser.add_argument("--weights", default=str(PROJECT_ROOT / "results" / "detector-field.pt"))
    parser.add_argument("--photos", default=None, help="photo folder (default: data/)")
    parser.add_argument("--json", default=str(PROJECT_ROOT / "results/benchmarks/prelabel.json"))
    args = parser.parse_args()

    folder = Path(args.photos or PROJECT_ROOT / "data" / f"photos-field-1280-{args.n}-s{args.seed}")
    t0 = time.perf_counter()
    photos = make_field_photos(args.n, folder, args.seed)
    render_s = time.perf_counter() - t0
    scale = 320 / photos.size[0]  # photo pixels → detector pixels (same aspect: one factor)
    results = {}
    for name, weights in (("detector", args.weights), ("colour", None)):
        t0 = time.perf_counter()
        proposals = propose_photos(folder, weights)
        seconds = time.perf_counter() - t0
        assert [p.name for p in proposals.images] == [p.name for p in photos.paths]
        figures = score_proposals(proposals.boxes_px * scale, proposals.found,
                                  photos.boxes_px * scale, photos.present, WITHIN_PX)  # fmt: skip
        results[name] = {"source": proposals.source, "seconds": seconds, "per_marker": figures}
    key = f"within_{WITHIN_PX:g}px_rate"
    detector = results["detector"]["per_marker"]
    record = {
        "what": "pre-label box centers within 2 px at 320×180, over photos where each is visible",
        "n_photos": args.n,
        "photo_size": list(photos.size),
        "seed": args.seed,
        "weights": str(Path(args.weights).relative_to(PROJECT_ROOT))
        if Path(args.weights).is_relative_to(PROJECT_ROOT)
        else str(args.weights),
        "fit": "letterbox (same aspect: resize only)",
        "target_rate": TARGET_RATE,
        "meets_target": all(detector[m][key] >= TARGET_RATE for m in detector),
        "results": results,
        "render_s": render_s,
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "command": "python benchmarks/prelabel.py --json results/benchmarks/prelabel.json",
    }
    write_json_atomic(args.json, record)
    for name, result in results.items():
        for marker, f in result["per_marker"].items():
            print(f"{name:9s} {marker:12s} visible {f['visible']:4d}  proposed "
                  f"{f['proposed_rate']:.3f}  within {WITHIN_PX:g} px {f[key]:.3f}  median "
                  f"{f['median_error_px']} px  false proposals {f['false_proposals']}")  # fmt: skip
    print(f"meets the {TARGET_RATE:.0%} target: {record['meets_target']}; wrote {args.json}")


if __name__ == "__main__":
    main()
