"""The driver: tasks on Ray (local or a cluster) or one after another, skipping what finished."""

from __future__ import annotations

import json
import os
import time
import traceback
from pathlib import Path
from typing import Any

from mowerlib.results import repo_relative, write_json_atomic
from mowerlib.sweep.record import summarise
from mowerlib.sweep.spec import SweepSpec, point_id, stage_params
from mowerlib.sweep.stages import finished_record, run_task
from mowerlib.sweep.task import SweepTask

__all__ = ["run_sweep", "listening_addresses"]


def run_sweep(spec: SweepSpec, out_dir: str | Path, address: str | None = None,
              num_cpus: int | None = None, sequential: bool = False,
              progress: bool = True) -> dict:  # fmt: skip
    """Run every (point, stage) task not finished before; write and return the summary.

    `sequential=True` runs the same tasks one after another in this process (no Ray): the
    baseline of the speed-up benchmark, and a way to debug a stage.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    spec_record = repo_relative(spec.__dict__)  # its files as the repository names them
    (out / "spec.json").write_text(json.dumps(spec_record, indent=1, default=list) + "\n")
    tasks: list[SweepTask] = []
    for point in spec.points():
        pid = point_id(point)
        for stage in spec.stages:
            task = SweepTask(pid, point, stage, out / "points" / pid / stage)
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
    elif todo:
        cluster.update(_run_on_ray(spec, tasks, address, num_cpus, bar))
    else:  # every task finished before: no Ray to start (its start is most of a rerun)
        cluster.update({"address": None, "nodes": [], "ray_used": False})
    bar.close()
    summary = summarise(spec, tasks, time.perf_counter() - t0, cluster)
    summary["floating_point_pins"] = _task_pins(tasks)
    write_json_atomic(out / "summary.json", summary)
    return summary


def _task_pins(tasks: list[SweepTask]) -> dict | str:
    """The pins every finished task's record says it computed under, when they all agree;
    else "mixed" (a resumed sweep's tasks under other pins, or records older than the field:
    each task's record.json says)."""
    seen = [t.record.get("floating_point_pins") for t in tasks if t.record is not None]
    return seen[0] if seen and all(p == seen[0] and p is not None for p in seen) else "mixed"


def _progress(total: int, done: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=done, desc="sweep tasks", unit="task", disable=not enabled)


def _chain(tasks: list[SweepTask]) -> dict[str, list[SweepTask]]:
    chains: dict[str, list[SweepTask]] = {}
    for t in tasks:
        chains.setdefault(t.point_id, []).append(t)
    return chains


def _run_sequential(spec: SweepSpec, tasks: list[SweepTask], bar) -> None:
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


def _run_on_ray(spec: SweepSpec, tasks: list[SweepTask], address: str | None,
                num_cpus: int | None, bar) -> dict:  # fmt: skip
    import ray

    own = not ray.is_initialized()
    # the pins set here reach every worker, a cluster's on other machines too
    from mowerlib.reproduction import current_pins

    runtime_env = {"env_vars": {k: v for k, v in current_pins().items() if v is not None}}
    if own:
        if address is None:  # a local Ray of our own, on loopback, stopped with the sweep
            ray.init(address="local", num_cpus=num_cpus or os.cpu_count(),
                     _node_ip_address="127.0.0.1", runtime_env=runtime_env,
                     include_dashboard=False, log_to_driver=False,
                     configure_logging=False)  # fmt: skip
        else:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False,
                     configure_logging=False)  # fmt: skip
    info = {"address": address or "local", "ray_used": True,
            "nodes": [n["NodeID"] for n in ray.nodes() if n["Alive"]]}
    try:
        remote = ray.remote(_remote_task)
        refs: dict[Any, SweepTask] = {}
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
