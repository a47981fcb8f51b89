"""`mowerlib sweep`: arguments, and a run inside a loopback-only namespace."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from mowerlib.sweep.runner import run_sweep
from mowerlib.sweep.spec import load_spec

__all__ = ["add_sweep_arguments", "main_sweep"]

NETNS_ENV = "MOWERLIB_SWEEP_NETNS"


def add_sweep_arguments(parser) -> None:
    parser.add_argument("spec", help="the sweep's YAML or JSON spec (see sweeps/)")
    parser.add_argument("--out", required=True, help="results folder (rerun to resume)")
    parser.add_argument("--address", default=None,
                        help="HOST:PORT of an existing Ray cluster (default: a local Ray)")
    parser.add_argument("--num-cpus", type=int, default=None,
                        help="CPUs of the local Ray (default: this machine's)")
    parser.add_argument("--sequential", action="store_true",
                        help="no Ray: the same tasks one after another in this process")
    parser.add_argument("--loopback-only", action="store_true",
                        help="run in a network namespace of its own with only 127.0.0.1 "
                             "(Ray's servers then listen on loopback alone; needs unshare)")
    parser.add_argument("--quiet", action="store_true")  # fmt: skip


def _reexec_in_loopback_namespace(argv: list[str]) -> int:
    """Run this sweep again inside `unshare --net --pid`: a network with only `lo` (every
    server Ray starts can listen on 127.0.0.1 alone) and a process tree of its own (when the
    sweep ends, every process it started ends with it)."""
    import subprocess
    import sys

    if shutil.which("unshare") is None or shutil.which("ip") is None:
        raise ValueError("--loopback-only needs unshare (util-linux) and ip (iproute2)")
    user = [] if os.geteuid() == 0 else ["--map-root-user"]
    cmd = ["unshare", "--net", "--pid", "--fork", "--mount-proc", *user, "sh", "-c",
           'ip link set lo up && exec "$@"', "sh", sys.executable, "-m", "mowerlib.cli",
           "sweep", *argv]  # fmt: skip
    return subprocess.run(cmd, env={**os.environ, NETNS_ENV: "1"}).returncode


def main_sweep(args) -> int:
    if args.loopback_only and os.environ.get(NETNS_ENV) != "1":
        if args.address is not None:
            raise ValueError("--loopback-only starts a local Ray; it cannot join --address")
        argv = [a for a in _argv_of(args) if a != "--loopback-only"]
        return _reexec_in_loopback_namespace(argv)
    spec = load_spec(args.spec)
    summary = run_sweep(spec, args.out, args.address, args.num_cpus, args.sequential,
                        progress=not args.quiet)  # fmt: skip
    print(f"sweep {spec.name}: {summary['tasks']} tasks, {summary['finished']} finished, "
          f"{summary['skipped']} skipped, {summary['failed']} failed, {summary['not_run']} "
          f"not run, on {len(summary['nodes'])} node(s) in {summary['wall_clock_s']:.0f} s; "
          f"{Path(args.out) / 'summary.json'}")  # fmt: skip
    return 0 if summary["failed"] == 0 and summary["not_run"] == 0 else 1


def _argv_of(args) -> list[str]:
    argv = [args.spec, "--out", args.out]
    if args.num_cpus is not None:
        argv += ["--num-cpus", str(args.num_cpus)]
    if args.sequential:
        argv.append("--sequential")
    if args.quiet:
        argv.append("--quiet")
    return argv
