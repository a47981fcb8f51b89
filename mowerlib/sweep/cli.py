"""`mowerlib sweep`: arguments, and the local Ray kept on loopback.

Ray (2.61) binds its gRPC servers to every interface whenever the machine's address is not
a loopback one, whatever `--node-ip-address` says. So a local sweep runs by default inside
a network namespace of its own that has only `lo` (`unshare --net`, with `--map-root-user`
when not root): there every server Ray starts listens on 127.0.0.1 and nothing else, and a
PID namespace (`--pid`) ends every process the sweep started when it ends. `--network host`
runs on the host's network instead (Ray then listens as it does by default); joining a
cluster with `--address` always does.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from mowerlib.sweep.runner import run_sweep
from mowerlib.sweep.spec import load_spec

__all__ = ["add_sweep_arguments", "main_sweep", "NETWORKS"]

NETNS_ENV = "MOWERLIB_SWEEP_NETNS"  # set inside the namespace: do not enter it twice
NETWORKS = ("loopback", "host")


def add_sweep_arguments(parser) -> None:
    parser.add_argument("spec", help="the sweep's YAML or JSON spec (see sweeps/)")
    parser.add_argument("--out", required=True, help="results folder (rerun to resume)")
    parser.add_argument("--address", default=None,
                        help="HOST:PORT of an existing Ray cluster (default: a local Ray)")
    parser.add_argument("--num-cpus", type=int, default=None,
                        help="CPUs of the local Ray (default: this machine's)")
    parser.add_argument("--sequential", action="store_true",
                        help="no Ray: the same tasks one after another in this process")
    parser.add_argument("--network", choices=NETWORKS, default="loopback",
                        help="loopback (default): a local Ray in a namespace with only "
                             "127.0.0.1; host: the machine's network")
    parser.add_argument("--no-pin", action="store_true",
                        help="keep this machine's own floating-point path instead of "
                             "mowerlib.reproduction.FLOATING_POINT_PINS (which `mowerlib "
                             "reproduce` sets too): faster, but other weights than the "
                             "committed records'")
    parser.add_argument("--quiet", action="store_true")  # fmt: skip


def loopback_command(argv: list[str]) -> list[str]:
    """`argv` (a command) inside new network and PID namespaces with `lo` up. When the
    outer `unshare` is killed, so is its child, the namespace's first process, and with it
    every process of the namespace (Ray's included): `--kill-child`."""
    missing = [tool for tool in ("unshare", "ip") if shutil.which(tool) is None]
    if missing:
        raise ValueError(f"--network loopback needs {' and '.join(missing)} (util-linux, "
                         "iproute2); or use --network host")  # fmt: skip
    user = [] if os.geteuid() == 0 else ["--map-root-user"]
    return ["unshare", "--net", "--pid", "--fork", "--kill-child", "--mount-proc", *user,
            "sh", "-c",
            'ip link set lo up && exec "$@"', "sh", *argv]  # fmt: skip


def main_sweep(args) -> int:
    if not args.no_pin:  # before any worker starts: the namespace's, Ray's and the pools'
        from mowerlib.reproduction import pin_floating_point

        pin_floating_point()
    local_ray = args.address is None and not args.sequential
    if local_ray and args.network == "loopback" and os.environ.get(NETNS_ENV) != "1":
        cmd = loopback_command([sys.executable, "-m", "mowerlib.cli", "sweep", *_argv_of(args)])
        run = subprocess.Popen(cmd, env={**os.environ, NETNS_ENV: "1"})
        # a SIGTERM to this process ends the namespace's too: unshare ignores SIGTERM while
        # it waits, so it is killed, and --kill-child takes every process inside with it
        signal.signal(signal.SIGTERM, lambda signum, frame: run.kill())
        code = run.wait()
        if code == 1 and not (Path(args.out) / "summary.json").exists():
            print("mowerlib sweep: could not start in a loopback namespace (unshare refused?); "
                  "--network host runs on the machine's network", file=sys.stderr)
        return code
    spec = load_spec(args.spec)
    summary = run_sweep(spec, args.out, args.address, args.num_cpus, args.sequential,
                        progress=not args.quiet)  # fmt: skip
    print(f"sweep {spec.name}: {summary['tasks']} tasks, {summary['finished']} finished, "
          f"{summary['skipped']} skipped, {summary['failed']} failed, {summary['not_run']} "
          f"not run, on {len(summary['nodes_this_run'])} node(s) in "
          f"{summary['wall_clock_s']:.0f} s; "
          f"{Path(args.out) / 'summary.json'}")  # fmt: skip
    return 0 if summary["failed"] == 0 and summary["not_run"] == 0 else 1


def _argv_of(args) -> list[str]:
    argv = [args.spec, "--out", args.out, "--network", args.network]
    if args.num_cpus is not None:
        argv += ["--num-cpus", str(args.num_cpus)]
    if args.quiet:
        argv.append("--quiet")
    if args.no_pin:
        argv.append("--no-pin")
    return argv
