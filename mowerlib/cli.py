"""The `mowerlib` command (see DESIGN.md's command-line contract)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["main"]


def _cmd_bench_sim(args: argparse.Namespace) -> int:
    from mowerlib.bench import bench_sim
    from mowerlib.results import write_json_atomic

    results = bench_sim(seconds_scale=args.scale, seed=args.seed)
    write_json_atomic(args.json, results)
    vec = results["vector_env_steps_per_s"]
    print(f"single env:        {results['single_env_steps_per_s']:>12,.0f} steps/s")
    for n, rate in vec.items():
        print(f"vector env ({n:>4}): {rate:>12,.0f} env-steps/s")
    print(f"sim render {results['render_resolution']}: {results['render_fps']:>9,.0f} frames/s")
    print(f"wrote {args.json}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from mowerlib.notebooks import NOTEBOOKS, run_notebook
    from mowerlib.results import results_dir

    results = results_dir(args.results)
    executed = Path(args.executed) if args.executed else results / "notebooks"
    wanted = set(args.only or [])
    t0 = time.perf_counter()
    for spec in NOTEBOOKS:
        if wanted and spec.stem not in wanted and spec.name not in wanted:
            continue
        print(f"running {spec.name}{' (smoke)' if args.smoke else ''} ...", flush=True)
        record = run_notebook(spec, results, executed, smoke=args.smoke)
        print(f"  done in {record['_wall_clock_s']:.1f} s → {results / (spec.stem + '.json')}")
    print(f"reproduction finished in {time.perf_counter() - t0:.1f} s; executed notebooks in "
          f"{executed}")  # fmt: skip
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mowerlib", description="Vision-only robot-mower docking: simulator, agent, tools."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="throughput benchmarks")
    bench_sub = bench.add_subparsers(dest="what", required=True)
    sim = bench_sub.add_parser("sim", help="simulator throughput (pinned to one core)")
    sim.add_argument("--json", required=True, help="where to write the figures")
    sim.add_argument("--scale", type=float, default=1.0, help="work per timing, relative")
    sim.add_argument("--seed", type=int, default=0)
    sim.set_defaults(func=_cmd_bench_sim)

    rep = sub.add_parser("reproduce", help="run the notebooks with papermill, regenerate results/")
    rep.add_argument("--smoke", action="store_true", help="small parameters (minutes)")
    rep.add_argument("--results", default=None, help="results directory (default: results/)")
    rep.add_argument("--executed", default=None, help="where executed notebooks go")
    rep.add_argument("--only", nargs="*", help="notebook names or stems to run")
    rep.set_defaults(func=_cmd_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "scale", 1.0) is not None and getattr(args, "scale", 1.0) <= 0:
        parser.error(f"--scale must be > 0, got {args.scale}")
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"mowerlib {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
