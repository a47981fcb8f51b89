"""The robustness sweep on a local Ray against the same tasks one after another.

    python benchmarks/sweep_speedup.py --json results/benchmarks/sweep_speedup.json

Both runs start from empty results folders (nothing to skip) and run the same spec
(sweeps/robustness.yaml by default) with the same `mowerlib` stages; the record has both
wall clocks, the speed-up and the machine's load while it ran (a shared machine's other
jobs take cores from both runs, not evenly).

`--processes` adds a third run per round: the same tasks on a pool of `--num-cpus` plain
worker processes (`concurrent.futures`, no Ray), the most two independent processes get
from this machine. It is the ceiling Ray's run is measured against, not a scheduler of
ours: single-stage specs only (the robustness sweep's).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import statistics
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import psutil

import mowerlib
from mowerlib.results import write_json_atomic
from mowerlib.sweep import SweepSpec, load_spec, run_sweep
from mowerlib.sweep.spec import point_id, stage_params
from mowerlib.sweep.stages import run_task


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spec", default="sweeps/robustness.yaml")
    parser.add_argument("--cases", type=int, default=None, help="only the first N cases")
    parser.add_argument("--num-cpus", type=int, default=os.cpu_count())
    parser.add_argument("--json", default="results/benchmarks/sweep_speedup.json")
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="alternate sequential and Ray this many times (the host's speed "
        "drifts; each round is a pair run back to back)",
    )
    parser.add_argument("--processes", action="store_true",
                        help="also run the tasks on a plain process pool (no Ray) each round")
    args = parser.parse_args()
    spec = load_spec(args.spec)
    if args.processes and len(spec.stages) != 1:
        parser.error(f"--processes takes a single-stage spec; {args.spec} has {spec.stages}")
    if args.cases is not None and "cases" in spec.grid:
        spec = SweepSpec(
            spec.name,
            spec.stages,
            {**spec.grid, "cases": spec.grid["cases"][: args.cases]},
            spec.params,
            spec.resources,
            spec.max_retries,
            spec.aggregate,
        )
    rounds = []
    for k in range(args.rounds):
        runs = one_round(spec, args.num_cpus, args.processes)
        runs["speedup"] = round(runs["sequential"]["wall_clock_s"] / runs["ray"]["wall_clock_s"], 2)
        if args.processes:
            runs["speedup_processes"] = round(
                runs["sequential"]["wall_clock_s"] / runs["processes"]["wall_clock_s"], 2)
        print(f"round {k + 1}: speed-up {runs['speedup']:.2f}× (processes, no Ray: "
              f"{runs.get('speedup_processes', '-')}×)", flush=True)
        rounds.append(runs)
    seq = [r["sequential"]["wall_clock_s"] for r in rounds]
    ray = [r["ray"]["wall_clock_s"] for r in rounds]
    speedup = statistics.median(seq) / statistics.median(ray)
    record = {
        "what": "the same sweep sequentially and on a local Ray, alternating",
        "command": "python benchmarks/sweep_speedup.py " + " ".join(sys.argv[1:]),
        "spec": args.spec, "points": len(spec.points()), "num_cpus": args.num_cpus,
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "mowerlib": str(Path(mowerlib.__file__).parent),
        # Ray's system settings from the environment (e.g. RAY_worker_niceness), inherited by
        # the local raylet this benchmark starts
        "ray_environment": {k: v for k, v in sorted(os.environ.items()) if k.startswith("RAY_")},
        "rounds": rounds,
        "speedup": round(speedup, 2), "speedup_is": "median sequential / median Ray wall clock",
        "speedup_per_round": [r["speedup"] for r in rounds], "target": 1.7,
    }  # fmt: skip
    if args.processes:
        pool = [r["processes"]["wall_clock_s"] for r in rounds]
        record["speedup_processes"] = round(statistics.median(seq) / statistics.median(pool), 2)
        record["speedup_processes_per_round"] = [r["speedup_processes"] for r in rounds]
        record["processes_are"] = (f"the same tasks on {args.num_cpus} plain worker processes "
                                   "(concurrent.futures, spawn), no Ray")  # fmt: skip
    write_json_atomic(args.json, record)
    print(
        f"speed-up {speedup:.2f}× on {args.num_cpus} CPUs (median of {args.rounds}); "
        f"wrote {args.json}"
    )
    return 0


def on_processes(spec: SweepSpec, out: str, num_cpus: int) -> dict:
    """The tasks of a single-stage `spec` on `num_cpus` worker processes started fresh (spawn,
    as Ray's workers are), each task written where the sweep would write it."""
    (stage,) = spec.stages
    mp = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(num_cpus, mp_context=mp) as pool:
        futures = [pool.submit(run_task, stage, point, stage_params(spec, point, stage),
                               str(Path(out) / "points" / point_id(point) / stage), {})
                   for point in spec.points()]  # fmt: skip
        records = [f.result() for f in futures]
    return {"tasks": len(records), "finished": len(records), "failed": 0,
            "per_task": records}  # fmt: skip


class CpuSampler(threading.Thread):
    """The CPU seconds (user + system) of this process and of every process it starts, read
    every `period_s` until stopped (a process's last reading before it exits counts): where a
    run's CPU goes — the tasks' worker processes, Ray's own processes, the driver."""

    def __init__(self, period_s: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.period_s = period_s
        self.me = psutil.Process()
        self.own_start = self._own()
        self.seen: dict[int, tuple[str, float]] = {}  # pid → (kind, CPU seconds)
        self.halt = threading.Event()

    def _own(self) -> float:
        t = self.me.cpu_times()
        return t.user + t.system

    def run(self) -> None:
        while not self.halt.wait(self.period_s):
            self.sample()

    def sample(self) -> None:
        for proc in self.me.children(recursive=True):
            try:
                kind = self.kind(" ".join(proc.cmdline()))
                t = proc.cpu_times()
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
            # a process read while it exits has an empty command line: keep its first kind
            kind = self.seen[proc.pid][0] if proc.pid in self.seen else kind
            self.seen[proc.pid] = (kind, t.user + t.system)

    @staticmethod
    def kind(cmdline: str) -> str:
        if "default_worker.py" in cmdline or cmdline.startswith("ray::"):
            return "ray_workers"
        if "multiprocessing" in cmdline:
            return "pool_workers"
        return "ray_daemons" if "ray" in cmdline else "other"

    def stop(self) -> dict:
        self.sample()
        self.halt.set()
        totals: dict[str, float] = {}
        for kind, cpu in self.seen.values():
            totals[kind] = totals.get(kind, 0.0) + cpu
        return {**{k: round(v, 1) for k, v in sorted(totals.items())},
                "driver": round(self._own() - self.own_start, 1),  # this process's threads
                "processes_seen": len(self.seen)}  # fmt: skip


def one_round(spec: SweepSpec, num_cpus: int, processes: bool = False) -> dict:
    runs = {}
    for mode in ("sequential", "ray", *(("processes",) if processes else ())):
        with tempfile.TemporaryDirectory(prefix=f"sweep-{mode}-") as out:
            load0 = os.getloadavg()[0]
            sampler = CpuSampler()
            sampler.start()
            t0 = time.perf_counter()
            if mode == "processes":
                summary = on_processes(spec, out, num_cpus)
            else:
                summary = run_sweep(spec, out, num_cpus=num_cpus,
                                    sequential=mode == "sequential", progress=False)  # fmt: skip
            wall = round(time.perf_counter() - t0, 1)
            cpu = sampler.stop()
            seconds = [r["seconds"] for r in summary["per_task"] if r["seconds"]]
            runs[mode] = {
                "wall_clock_s": wall,
                # CPU seconds by process kind (sampled every 0.5 s): what the cores did
                "cpu_seconds": cpu,
                "tasks": summary["tasks"],
                "finished": summary["finished"],
                "failed": summary["failed"],
                # the tasks' own time: what the wall clock would be without
                # scheduling, start-up and the machine's other work
                "task_seconds_sum": round(sum(seconds), 1),
                "task_seconds_max": round(max(seconds), 1),
                "load_average_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
            }
        print(f"{mode}: {runs[mode]}", flush=True)
    return runs


if __name__ == "__main__":
    raise SystemExit(main())
