"""What one task does: a pipeline stage through the `mowerlib` command line, written
atomically into its results folder."""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path

from mowerlib.results import write_json_atomic

__all__ = ["STAGES", "run_task", "finished_record"]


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
    """The four-phase curriculum from the point's seed; `set` (in the point or the params):
    CurriculumConfig settings changed, as `mowerlib train --set`."""
    argv = ["train", "--out", out / "agent.pt", "--seed", _seed(point, params), "--quiet"]
    if params.get("phase_env_steps") is not None:
        argv += ["--phase-env-steps", params["phase_env_steps"]]
    if params.get("num_envs") is not None:
        argv += ["--num-envs", params["num_envs"]]
    if params.get("train_reality") is not None:
        argv += ["--train-reality", params["train_reality"]]
    settings = {**params.get("set", {}), **point.get("set", {})}  # a tuning study's changes
    argv += [a for k, v in settings.items() for a in ("--set", f"{k}={json.dumps(v)}")]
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


def _agent_file(inputs: Mapping, params: Mapping, stage: str) -> str:
    agent = _upstream_file(inputs, "agent") or params.get("agent")
    if agent is None:
        raise ValueError(f"{stage} needs an agent: an agent stage upstream, or params.agent")
    return agent


def _evaluate(point, params, out: Path, argv: list) -> dict:
    """`mowerlib evaluate` into `out` with the point's protocol (and `n`), then `argv`;
    returns its summary."""
    protocol = point.get("protocol", params.get("protocol", "paper90"))
    argv = ["evaluate", "--out", out, "--protocol", protocol, *argv]
    if params.get("n") is not None:
        argv += ["--n", params["n"]]
    _cli(argv)
    return json.loads((out / "summary.json").read_text())


def stage_evaluate(point, params, inputs, out: Path) -> dict:
    """`mowerlib evaluate` with this point's agent (upstream, or `params.agent`), detector
    (upstream, `params.detector`, or none) and reality; returns its summary."""
    detector = _upstream_file(inputs, "detector") or params.get("detector")
    controller = point.get("controller", params.get("controller", "ddqn"))
    argv = ["--seed", point.get("run_seed", _seed(point, params)),
            "--reality", _reality_file(point, params, out), "--controller", controller]  # fmt: skip
    if controller == "ddqn":
        argv += ["--agent", _agent_file(inputs, params, "evaluate")]
    if detector:
        argv += ["--detector", detector, "--style", params.get("style", "field")]
    if params.get("loop", False):
        argv += ["--loop"]
    return _evaluate(point, params, out, argv)


def stage_perfect(point, params, inputs, out: Path) -> dict:
    """The upstream agent (or `params.agent`) in the training env with perfect readings, as
    notebook 02 checks it: `mowerlib evaluate` with no detector and no reality model."""
    argv = ["--agent", _agent_file(inputs, params, "perfect"), "--seed", _seed(point, params)]
    return _evaluate(point, params, out, argv)


STAGES: dict[str, Callable] = {
    "detector": stage_detector,
    "agent": stage_agent,
    "evaluate": stage_evaluate,
    "perfect": stage_perfect,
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
    """The Ray node running this task, or `local-<host>` outside Ray (`--sequential`)."""
    import ray

    if ray.is_initialized():
        return ray.get_runtime_context().get_node_id()
    return f"local-{socket.gethostname()}"


def finished_record(final_dir: Path) -> dict | None:
    path = final_dir / "record.json"
    if not path.is_file():
        return None
    return {**json.loads(path.read_text()), "dir": str(final_dir)}
