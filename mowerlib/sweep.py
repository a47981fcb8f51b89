"""Sweeps on Ray: many independent runs of the pipeline, resumable, on this machine or a cluster.

`mowerlib sweep SPEC --out DIR [--address HOST:PORT]` reads a YAML or JSON spec:

```yaml
name: multiseed
stages: [detector, agent, evaluate]      # run in this order for every grid point
grid: {seed: [0, 1, 2, 3, 4]}            # the cartesian product of these is the grid;
                                         # a factor `<stage>.<arg>` varies a stage's arg
params:                                  # fixed arguments of each stage
  detector: {n: 3000, epochs: 24}
  agent: {phase_env_steps: null}
  evaluate: {protocol: paper90, reality: default}
resources: {detector: 1, agent: 1}       # CPUs per task of a stage (default 1)
max_retries: 2                           # a failing task is tried this many more times
aggregate: table1                        # how DIR/summary.json sums the grid up
```

Each (grid point, stage) is one Ray task with its CPUs declared; a point's stages form a
chain (each task gets its upstream results directory). A task writes into a temporary
folder beside its final one and renames it when done, with `record.json` (the node that ran
it, its seconds, its figures), so a rerun of the same sweep skips every finished task and a
crash loses only the task it interrupted. A task that still fails after `max_retries` is
reported with its error; its point's later stages are reported as not run, the rest go on.
`DIR/summary.json` (written atomically) holds `tasks`, `finished`, `skipped`, `failed`,
every task's node and seconds, and the aggregate over the grid.

Without `--address` a local Ray starts on this machine's cores (node address 127.0.0.1, no
dashboard) and stops with the sweep; with it, the sweep joins an existing cluster (every
node must see DIR, e.g. on a shared file system, and have mowerlib installed). The stages
call the `mowerlib` command line in the task's process, so a spec names nothing but the
documented commands' arguments.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shutil
import socket
import time
import traceback
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mowerlib.results import write_json_atomic

__all__ = ["SweepSpec", "load_spec", "run_sweep", "STAGES", "AGGREGATES", "point_id"]


# ---------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class SweepSpec:
    name: str
    stages: tuple[str, ...]
    grid: dict[str, list]
    params: dict[str, dict] = field(default_factory=dict)
    resources: dict[str, float] = field(default_factory=dict)
    max_retries: int = 2
    aggregate: str | None = None

    def __post_init__(self) -> None:
        unknown = [s for s in self.stages if s not in STAGES]
        if not self.stages or unknown:
            raise ValueError(f"sweep stages must be some of {sorted(STAGES)}, got "
                             f"{list(self.stages)}")  # fmt: skip
        for factor, levels in self.grid.items():
            if not isinstance(levels, list) or not levels:
                raise ValueError(f"grid.{factor} must be a non-empty list, got {levels!r}")
        extra = sorted(set(self.params) - set(self.stages))
        if extra:
            raise ValueError(f"params for stages not in the sweep: {extra}")
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise ValueError(f"max_retries must be an integer ≥ 0, got {self.max_retries!r}")
        if self.aggregate is not None and self.aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {sorted(AGGREGATES)}, got "
                             f"{self.aggregate!r}")  # fmt: skip

    def points(self) -> list[dict]:
        factors = sorted(self.grid)
        return [dict(zip(factors, combo, strict=True))
                for combo in itertools.product(*(self.grid[f] for f in factors))]  # fmt: skip


def load_spec(path: str | Path) -> SweepSpec:
    """A spec from YAML (`.yaml`/`.yml`) or JSON; errors name the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep spec {path} does not exist")
    text = path.read_text()
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:
        raise ValueError(f"sweep spec {path} does not parse: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"sweep spec {path} must be a mapping, got {type(data).__name__}")
    known = {"name", "stages", "grid", "params", "resources", "max_retries", "aggregate"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"sweep spec {path}: unknown keys {unknown}; known: {sorted(known)}")
    try:
        return SweepSpec(name=str(data.get("name", path.stem)),
                         stages=tuple(data.get("stages") or ()), grid=dict(data.get("grid") or {}),
                         params=dict(data.get("params") or {}),
                         resources=dict(data.get("resources") or {}),
                         max_retries=data.get("max_retries", 2),
                         aggregate=data.get("aggregate"))  # fmt: skip
    except ValueError as exc:
        raise ValueError(f"sweep spec {path}: {exc}") from None


def stage_params(spec: SweepSpec, point: Mapping[str, Any], stage: str) -> dict:
    """`params.<stage>` with the point's `<stage>.<name>` factors on top: a grid can vary
    any argument of a stage (`evaluate.protocol: [paper90, random]`)."""
    prefix = f"{stage}."
    return {**spec.params.get(stage, {}),
            **{k[len(prefix):]: v for k, v in point.items() if k.startswith(prefix)}}


def point_id(point: Mapping[str, Any]) -> str:
    """A readable, stable folder name for a grid point (`seed=3`, or `factor=slip,level=0.1`)."""
    text = ",".join(f"{k}={point[k]}" for k in sorted(point))
    safe = "".join(c if c.isalnum() or c in "=,.-_" else "_" for c in text)[:80]
    return f"{safe}-{hashlib.sha1(text.encode()).hexdigest()[:6]}"


# ---------------------------------------------------------------------- stages
def _cli(argv: list[str]) -> None:
    from mowerlib.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse refuses an argument: an error of this task
        code = exc.code
    if code not in (0, None):
        raise RuntimeError(f"mowerlib {' '.join(map(str, argv))} exited with {code}")


def _seed(point: Mapping, params: Mapping) -> int:
    return int(point.get("seed", params.get("seed", 0)))


def stage_detector(point, params, inputs, out: Path) -> dict:
    """A dataset of `n` images (`style`, the point's seed) and a detector trained on it."""
    seed, style = _seed(point, params), params.get("style", "field")
    data = out / "data"
    _cli(["dataset", "--style", style, "--n", params.get("n", 3000), "--out", data,
          "--seed", seed, "--quiet"])  # fmt: skip
    argv = ["detector", "train", "--data", data, "--out", out / "detector.pt", "--seed", seed,
            "--threads", 1, "--quiet"]  # fmt: skip
    if params.get("epochs") is not None:
        argv += ["--epochs", params["epochs"]]
    _cli(argv)
    _cli(["detector", "eval", "--data", data, "--weights", out / "detector.pt",
          "--json", out / "detector_eval.json"])  # fmt: skip
    if not params.get("keep_data", False):
        shutil.rmtree(data)  # thousands of images; the weights and the figures stay
    return {"detector": "detector.pt", **json.loads((out / "detector_eval.json").read_text())}


def stage_agent(point, params, inputs, out: Path) -> dict:
    """The four-phase curriculum from the point's seed."""
    argv = ["train", "--out", out / "agent.pt", "--seed", _seed(point, params), "--quiet"]
    if params.get("phase_env_steps") is not None:
        argv += ["--phase-env-steps", params["phase_env_steps"]]
    if params.get("num_envs") is not None:
        argv += ["--num-envs", params["num_envs"]]
    _cli(argv)
    return {"agent": "agent.pt"}


def _reality_file(point, params, out: Path) -> str:
    """The point's reality: `reality` (ideal | default | fields) with a `factor` at a
    `level` on top (`mowerlib.robustness.FACTORS`)."""
    from mowerlib.reality import load_reality
    from mowerlib.robustness import FACTORS

    base = point.get("reality", params.get("reality", "default"))
    reality = load_reality(base) if isinstance(base, str) else None
    values = {} if reality is None else json.loads(json.dumps(reality.__dict__))
    if isinstance(base, Mapping):
        values.update(base)
    if "factor" in point:
        spec = FACTORS[point["factor"]]
        for name, per_unit in spec["fields"].items():
            value = per_unit * float(point["level"])
            values[name] = int(round(value)) if name == "latency_steps" else value
    path = out / "reality.json"
    path.write_text(json.dumps(values))
    return str(path)


def _upstream_file(inputs: Mapping, stage: str) -> str | None:
    """The file an upstream stage made (its record's figures name it), as a path."""
    record = inputs.get(stage)
    if record is None:
        return None
    return str(Path(record["dir"]) / record["figures"][stage])


def stage_evaluate(point, params, inputs, out: Path) -> dict:
    """`mowerlib evaluate` with this point's agent (upstream, or `params.agent`), detector
    (upstream, `params.detector`, or none) and reality; returns its summary."""
    agent = _upstream_file(inputs, "agent") or params.get("agent")
    detector = _upstream_file(inputs, "detector") or params.get("detector")
    argv = ["evaluate", "--out", out, "--seed", point.get("run_seed", _seed(point, params)),
            "--reality", _reality_file(point, params, out),
            "--protocol", point.get("protocol", params.get("protocol", "paper90"))]  # fmt: skip
    controller = point.get("controller", params.get("controller", "ddqn"))
    argv += ["--controller", controller]
    if controller == "ddqn":
        if agent is None:
            raise ValueError("evaluate needs an agent: an agent stage upstream, or params.agent")
        argv += ["--agent", agent]
    if detector:
        argv += ["--detector", detector, "--style", params.get("style", "field")]
    if params.get("n") is not None:
        argv += ["--n", params["n"]]
    if params.get("loop", False):
        argv += ["--loop"]
    _cli(argv)
    return json.loads((out / "summary.json").read_text())


STAGES: dict[str, Callable] = {
    "detector": stage_detector,
    "agent": stage_agent,
    "evaluate": stage_evaluate,
}
"""Stage name → function(point, params, inputs, out) → record; `inputs` maps an upstream
stage's name to its record (with `dir`, its results folder)."""


# ---------------------------------------------------------------------- one task
def run_task(stage: str, point: dict, params: dict, final_dir: str, inputs: dict) -> dict:
    """Run one stage of one point into `final_dir`, atomically; its record (also in
    `final_dir/record.json`). Runs in a Ray worker (or in-process for a plain loop)."""
    import torch

    torch.set_num_threads(1)  # one task, one core: the task's declared CPU
    final = Path(final_dir)
    tmp = final.parent / f".{final.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir(parents=True)
    t0 = time.perf_counter()
    try:
        figures = STAGES[stage](point, params, inputs, tmp)
        record = {"stage": stage, "point": point, "status": "finished",
                  "seconds": round(time.perf_counter() - t0, 3), "node": _node(),
                  "host": socket.gethostname(), "pid": os.getpid(),
                  "figures": figures}  # fmt: skip
        write_json_atomic(tmp / "record.json", record)
        if final.exists():  # a duplicate run of a retried task finished first
            shutil.rmtree(tmp)
        else:
            os.replace(tmp, final)
        return {**json.loads((final / "record.json").read_text()), "dir": str(final)}
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _node() -> str:
    try:
        import ray

        if ray.is_initialized():
            return ray.get_runtime_context().get_node_id()
    except Exception:  # not in a Ray worker
        pass
    return f"local-{socket.gethostname()}"


def finished_record(final_dir: Path) -> dict | None:
    path = final_dir / "record.json"
    if not path.is_file():
        return None
    return {**json.loads(path.read_text()), "dir": str(final_dir)}


# ---------------------------------------------------------------------- the driver
@dataclass
class _Task:
    point_id: str
    point: dict
    stage: str
    final: Path
    record: dict | None = None  # finished or skipped
    error: str = ""
    status: str = "pending"  # finished | skipped | failed | not_run


def run_sweep(spec: SweepSpec, out_dir: str | Path, address: str | None = None,
              num_cpus: int | None = None, sequential: bool = False,
              progress: bool = True) -> dict:  # fmt: skip
    """Run every (point, stage) task not finished before; write and return the summary.

    `sequential=True` runs the same tasks one after another in this process (no Ray): the
    baseline of the speed-up benchmark, and a way to debug a stage.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec.__dict__, indent=1, default=list) + "\n")
    tasks: list[_Task] = []
    for point in spec.points():
        pid = point_id(point)
        for stage in spec.stages:
            task = _Task(pid, point, stage, out / "points" / pid / stage)
            task.record = finished_record(task.final)
            if task.record is not None:
                task.status = "skipped"
            tasks.append(task)
    t0 = time.perf_counter()
    todo = [t for t in tasks if t.status == "pending"]
    bar = _progress(len(tasks), len(tasks) - len(todo), progress)
    cluster: dict[str, Any] = {"mode": "sequential" if sequential else "ray"}
    if sequential:
        _run_sequential(spec, tasks, bar)
    else:
        cluster.update(_run_on_ray(spec, tasks, address, num_cpus, bar))
    bar.close()
    summary = _summarise(spec, tasks, time.perf_counter() - t0, cluster)
    write_json_atomic(out / "summary.json", summary)
    return summary


def _progress(total: int, done: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=done, desc="sweep tasks", unit="task", disable=not enabled)


def _chain(tasks: list[_Task]) -> dict[str, list[_Task]]:
    chains: dict[str, list[_Task]] = {}
    for t in tasks:
        chains.setdefault(t.point_id, []).append(t)
    return chains


def _run_sequential(spec: SweepSpec, tasks: list[_Task], bar) -> None:
    for chain in _chain(tasks).values():
        inputs: dict[str, dict] = {}
        broken = ""
        for t in chain:
            if t.status == "skipped":
                inputs[t.stage] = t.record
                continue
            if broken:
                t.status, t.error = "not_run", f"upstream stage {broken} failed"
                bar.update(1)
                continue
            for _attempt in range(spec.max_retries + 1):
                try:
                    t.record = run_task(t.stage, t.point, stage_params(spec, t.point, t.stage),
                                        str(t.final), dict(inputs))  # fmt: skip
                    t.status = "finished"
                    break
                except Exception:
                    t.error = traceback.format_exc(limit=5)
                    t.status = "failed"
            if t.status == "failed":
                broken = t.stage
            else:
                inputs[t.stage] = t.record
            bar.update(1)


def _remote_task(stage, point, params, final_dir, names, *upstream):
    """Ray's task body: the upstream records arrive as top-level arguments (resolved)."""
    return run_task(stage, point, params, final_dir, dict(zip(names, upstream, strict=True)))


def _run_on_ray(spec: SweepSpec, tasks: list[_Task], address: str | None,
                num_cpus: int | None, bar) -> dict:  # fmt: skip
    import ray

    own = not ray.is_initialized()
    if own:
        if address is None:  # a local Ray of our own, on loopback, stopped with the sweep
            ray.init(num_cpus=num_cpus or os.cpu_count(), _node_ip_address="127.0.0.1",
                     include_dashboard=False, log_to_driver=False,
                     configure_logging=False)  # fmt: skip
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    info = {"address": address or "local",
            "nodes": [n["NodeID"] for n in ray.nodes() if n["Alive"]]}
    try:
        remote = ray.remote(_remote_task)
        refs: dict[Any, _Task] = {}
        for chain in _chain(tasks).values():
            upstream: dict[str, Any] = {}
            for t in chain:
                if t.status == "skipped":
                    upstream[t.stage] = t.record
                    continue
                ref = remote.options(
                    num_cpus=float(spec.resources.get(t.stage, 1)),
                    max_retries=spec.max_retries, retry_exceptions=True,
                    name=f"{t.point_id}/{t.stage}",
                ).remote(t.stage, t.point, stage_params(spec, t.point, t.stage), str(t.final),
                         list(upstream), *upstream.values())  # fmt: skip
                refs[ref] = t
                upstream[t.stage] = ref
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            t = refs[done[0]]
            try:
                t.record, t.status = ray.get(done[0]), "finished"
            except Exception as exc:  # after its retries; or an upstream stage's error
                t.status, t.error = "failed", str(exc)[-3000:]
            bar.update(1)
        for chain in _chain(tasks).values():  # after a failed stage, the rest never ran
            failed = [t.stage for t in chain if t.status == "failed"]
            for t in chain[[c.stage for c in chain].index(failed[0]) + 1:] if failed else []:
                t.status, t.error = "not_run", f"upstream stage {failed[0]} failed"
        info["listening"] = listening_addresses()  # the workers' servers included
    finally:
        if own:
            ray.shutdown()  # stops exactly the local processes this sweep started
    return info


def listening_addresses() -> list[str]:
    """The TCP addresses that this machine's Ray processes listen on (for the record and the
    loopback test): `ss`-like, through psutil."""
    import psutil

    out = set()
    for conn in psutil.net_connections(kind="tcp"):
        if conn.status != psutil.CONN_LISTEN or conn.pid is None:
            continue
        try:
            name = " ".join(psutil.Process(conn.pid).cmdline()[:2])
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        if "ray" in name or "raylet" in name or "gcs_server" in name:
            out.add(f"{conn.laddr.ip}:{conn.laddr.port}")
    return sorted(out)


# ---------------------------------------------------------------------- the record
def _summarise(spec: SweepSpec, tasks: list[_Task], seconds: float, cluster: dict) -> dict:
    rows = []
    for t in tasks:
        rec = t.record or {}
        rows.append({"point": t.point, "point_id": t.point_id, "stage": t.stage,
                     "status": t.status, "node": rec.get("node"), "host": rec.get("host"),
                     "seconds": rec.get("seconds"), "dir": str(t.final),
                     **({"error": t.error} if t.error else {})})  # fmt: skip
    count = lambda s: sum(t.status == s for t in tasks)  # noqa: E731
    summary = {
        "name": spec.name, "tasks": len(tasks), "finished": count("finished"),
        "skipped": count("skipped"), "failed": count("failed"), "not_run": count("not_run"),
        "wall_clock_s": round(seconds, 2), "cluster": cluster,
        "nodes": sorted({r["node"] for r in rows if r["node"]}), "per_task": rows,
    }  # fmt: skip
    if spec.aggregate is not None:
        done = [t for t in tasks if t.status in ("finished", "skipped")]
        summary["aggregate"] = AGGREGATES[spec.aggregate](spec, done)
    return summary


def _evaluations(tasks: list[_Task]) -> list[tuple[dict, dict]]:
    return [(t.point, t.record["figures"]) for t in tasks if t.stage == "evaluate"]


def aggregate_table1(spec: SweepSpec, tasks: list[_Task]) -> dict:
    """Table I over the grid's runs (seeds): per cell the mean and a 95 % bootstrap interval
    (scipy.stats.bootstrap, BCa, 9999 resamples, fixed seed); the pooled success rate with
    a Wilson interval; how many runs are at or below the paper in every cell."""
    import numpy as np
    from scipy import stats

    from mowerlib.report import PAPER_TABLE1

    runs = _evaluations(tasks)
    if not runs:
        return {"n_seeds": 0}
    table: dict[str, dict[str, dict]] = {}
    for row, cols in PAPER_TABLE1.items():
        table[row] = {}
        for col, paper in cols.items():
            values = np.array([fig["table1"][row][col] for _, fig in runs], dtype=float)
            cell = {"mean": float(values.mean()), "values": values.tolist(), "paper": paper}
            if len(values) >= 2 and np.ptp(values) > 0:
                ci = stats.bootstrap((values,), np.mean, confidence_level=0.95,
                                     n_resamples=9999, method="BCa",
                                     random_state=np.random.default_rng(0)).confidence_interval
                cell["ci_low"], cell["ci_high"] = float(ci.low), float(ci.high)
            else:  # one run, or all equal: no spread to resample
                cell["ci_low"] = cell["ci_high"] = float(values.mean())
            table[row][col] = cell
    k = int(sum(fig["n_success"] for _, fig in runs))
    n = int(sum(fig["n_trials"] for _, fig in runs))
    wilson = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    below = [all(fig["table1"][r][c] <= PAPER_TABLE1[r][c] for r in PAPER_TABLE1
                 for c in PAPER_TABLE1[r]) for _, fig in runs]  # fmt: skip
    return {
        "n_seeds": len(runs),
        "seeds": [p.get("seed") for p, _ in runs],
        "table1": table,
        "success": {"k": k, "n": n, "rate": k / n, "ci_low": float(wilson.low),
                    "ci_high": float(wilson.high),
                    "per_seed": [fig["success_rate"] for _, fig in runs]},  # fmt: skip
        "seeds_at_or_below_paper_in_every_cell": int(sum(below)),
    }


def aggregate_robustness(spec: SweepSpec, tasks: list[_Task]) -> dict:
    """Per factor, controller and level: the success rate and Table I (as the in-process
    robustness sweep reports them)."""
    out: dict[str, Any] = {}
    for point, fig in sorted(_evaluations(tasks), key=lambda r: (str(r[0].get("factor")),
                                                                 float(r[0].get("level", 0)))):
        factor = out.setdefault(str(point.get("factor")), {})
        ctl = factor.setdefault(str(point.get("controller", "ddqn")), [])
        ctl.append({"level": point.get("level"), "success_rate": fig["success_rate"],
                    "table1": fig["table1"]})  # fmt: skip
    return out


AGGREGATES: dict[str, Callable] = {"table1": aggregate_table1,
                                   "robustness": aggregate_robustness}  # fmt: skip


# ---------------------------------------------------------------------- command line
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
