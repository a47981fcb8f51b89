"""`mowerlib bench sim` at this tree against the same benchmark at an earlier revision.

    python benchmarks/sim_vs_revision.py --base 35d94b9 --rounds 7 \
        --json results/benchmarks/sim_vs_35d94b9.json

The base revision is checked out into a temporary git worktree and imported from there
(PYTHONPATH), with this tree's interpreter and packages. Each round runs the two in separate
processes at the same time, both pinned to the same core and timed by the CPU time each got
(`time.process_time` in place of the wall clock): a virtual machine's neighbours steal time
from both alike, which alternating runs on a shared host do not guarantee (seen here: the
same tree's figures varied by 2x from one run to the next). Each figure is the best of its
rounds; the record keeps every round and the load average around each.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from mowerlib.results import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
RUN = ("import json, sys, time; time.perf_counter = time.process_time; "
       "from mowerlib.bench import bench_sim; json.dump(bench_sim(float(sys.argv[1])), sys.stdout)")


def _flat(figures: dict) -> dict[str, float]:
    out = {"single": figures["single_env_steps_per_s"], "render": figures["render_fps"]}
    out.update({f"vec{k}": v for k, v in figures["vector_env_steps_per_s"].items()})
    return out


def _start(tree: Path, scale: float) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.Popen([sys.executable, "-c", RUN, str(scale)], cwd=tree, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _figures(process: subprocess.Popen) -> dict[str, float]:
    out, err = process.communicate()
    if process.returncode != 0:
        raise RuntimeError(f"bench_sim failed ({process.returncode}): {err[-2000:]}")
    return _flat(json.loads(out))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", required=True, help="git revision to compare against")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--json", required=True)
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, got {args.rounds}")
    base_sha = subprocess.run(["git", "rev-parse", args.base], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout.strip()
    head_sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout.strip()
    rounds: dict[str, list] = {"base": [], "head": []}
    with tempfile.TemporaryDirectory(prefix="sim-base-") as tmp:
        base_tree = Path(tmp) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), base_sha],
                       cwd=ROOT, check=True, capture_output=True)
        try:
            for i in range(args.rounds):
                load = os.getloadavg()[0]
                running = {"base": _start(base_tree, args.scale), "head": _start(ROOT, args.scale)}
                for name, process in running.items():  # bench_sim pins both to the same core
                    figures = _figures(process)
                    rounds[name].append({"figures": figures, "load_before": load,
                                         "load_after": os.getloadavg()[0]})
                    print(f"round {i + 1}/{args.rounds} {name}: "
                          + ", ".join(f"{k} {v:,.0f}" for k, v in figures.items()),
                          flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)],
                           cwd=ROOT, check=False, capture_output=True)
    best = {name: {k: max(r["figures"][k] for r in runs) for k in runs[0]["figures"]}
            for name, runs in rounds.items()}
    ratio = {k: best["head"][k] / best["base"][k] for k in best["base"]}
    per_round = {k: sorted(h["figures"][k] / b["figures"][k]
                           for b, h in zip(rounds["base"], rounds["head"], strict=True))
                 for k in best["base"]}  # fmt: skip
    record = {"base": base_sha, "head": head_sha, "rounds": args.rounds, "scale": args.scale,
              "timing": "CPU seconds, both trees at once on one core",
              "best": best, "head_over_base": ratio,
              "head_over_base_median_of_rounds": {k: v[len(v) // 2] for k, v in per_round.items()},
              "within_10_percent_or_better": {k: r >= 0.9 for k, r in ratio.items()},
              "every_round": rounds, "cpu_count": os.cpu_count()}
    write_json_atomic(args.json, record)
    for k, r in ratio.items():
        print(f"{k:>8}: base {best['base'][k]:>12,.0f}  head {best['head'][k]:>12,.0f}  "
              f"head/base {r:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
