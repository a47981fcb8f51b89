"""What one task does: a pipeline stage, calling the library with typed arguments (as the
`mowerlib` commands do), written atomically into its results folder."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import socket
import time
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path

from mowerlib.reproduction import current_pins
from mowerlib.results import repo_relative, to_jsonable, write_json_atomic
from mowerlib.sweep.task import point_id

__all__ = ["STAGES", "run_task", "finished_record"]


def _seed(point: Mapping, params: Mapping) -> int:
    return int(point.get("seed", params.get("seed", 0)))


def _as_written(data: dict) -> dict:
    """`data` as its JSON file holds it (plain types, paths relative to the repository)."""
    return json.loads(json.dumps(repo_relative(to_jsonable(data)), allow_nan=False))


def stage_detector(point, params, inputs, out: Path) -> dict:
    """A dataset of `n` images (`style`, the point's seed) and a detector trained on it."""
    from mowerlib.detect.infer import MarkerDetector
    from mowerlib.detect.labels import load_split
    from mowerlib.detect.metrics import evaluate_detector
    from mowerlib.detect.model import DetectorConfig
    from mowerlib.detect.train import DetectorTrainConfig, train_detector

    seed, style, n = _seed(point, params), params.get("style", "field"), int(params.get("n", 3000))
    data = out / "data"
    if style == "mujoco":
        from mowerlib.world.mujoco.dataset import make_mujoco_dataset

        make_mujoco_dataset(n, data, seed, progress=False)
    else:
        from mowerlib.detect.dataset import make_dataset

        make_dataset(style, n, data, seed, progress=False)
    train = dataclasses.replace(DetectorTrainConfig(), seed=seed, threads=1, **(
        {"epochs": int(params["epochs"])} if params.get("epochs") is not None else {}))
    # the record names the dataset by what makes it again, not by the stage's temporary
    # folder (renamed when the stage ends; the images are deleted unless `keep_data`)
    dataset = {"style": style, "n": n, "seed": seed, "kept": bool(params.get("keep_data"))}
    train_detector(data, out / "detector.pt", DetectorConfig(), train, progress=False,
                   data_record=dataset)  # fmt: skip
    detector = MarkerDetector.load(out / "detector.pt")
    size = (detector.config.image_width, detector.config.image_height)
    metrics = evaluate_detector(detector, load_split(data, "test", size))
    metrics.update({"data": dataset, "split": "test", "weights": "detector.pt"})
    write_json_atomic(out / "detector_eval.json", metrics)
    if not params.get("keep_data", False):
        shutil.rmtree(data)  # thousands of images; the weights and the figures stay
    return {"detector": "detector.pt", **_as_written(metrics)}


def stage_agent(point, params, inputs, out: Path) -> dict:
    """The four-phase curriculum from the point's seed; `set` (in the point or the params):
    CurriculumConfig settings changed, as `mowerlib train --set`."""
    from mowerlib.agent import CurriculumConfig, train
    from mowerlib.reality import load_reality

    reality = params.get("train_reality")
    steps, envs = params.get("phase_env_steps"), params.get("num_envs")
    config = CurriculumConfig.for_run(
        _seed(point, params), num_envs=None if envs is None else int(envs),
        phase_max_env_steps=None if steps is None else int(steps),
        train_reality=load_reality(reality) if reality is not None else None)  # fmt: skip
    settings = {**params.get("set", {}), **point.get("set", {})}  # a tuning study's changes
    train(out / "agent.pt", config.with_settings(settings) if settings else config,
          progress=False)  # fmt: skip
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


def _input_file(inputs: Mapping, stage: str, params: Mapping, point: Mapping) -> str | None:
    """The file `stage` (agent, detector) supplies to this point: its upstream stage's,
    `params.<stage>`, or the finished `stage` of the point with the same seed in the sweep
    folder `params.<stage>_from_sweep`, else `params.from_sweep` (the same agents and
    detectors, not made again)."""
    found = _upstream_file(inputs, stage) or params.get(stage)
    key = f"{stage}_from_sweep" if params.get(f"{stage}_from_sweep") else "from_sweep"
    if found is not None or not params.get(key):
        return found
    seed = _seed(point, params)
    folder = Path(params[key]) / "points" / point_id({"seed": seed}) / stage
    record = finished_record(folder)
    if record is None:
        raise ValueError(f"{key} {params[key]} has no finished {stage} stage "
                         f"for seed {seed} ({folder}); run that sweep first")  # fmt: skip
    return str(folder / record["figures"][stage])


def _agent_file(inputs: Mapping, params: Mapping, stage: str, point: Mapping) -> str:
    """The point's agent: an agent stage upstream, `params.agent`, or `params.from_sweep`'s."""
    agent = _input_file(inputs, "agent", params, point)
    if agent is None:
        raise ValueError(f"{stage} needs an agent: an agent stage upstream, params.agent, "
                         "or params.from_sweep")  # fmt: skip
    return agent


def _loop_control(point, params, world: str):
    """The loop `loop` names: None (the default loop, set for the agent and the world's
    latency by `mowerlib.evaluate.run`), or "plain": the paper's (`ControlConfig.plain`)."""
    loop = point.get("loop", params.get("loop", "default"))
    if loop == "default":
        return None
    if loop == "plain":
        from mowerlib.control import ControlConfig

        return ControlConfig.plain()
    raise ValueError(f"loop must be 'default' or 'plain', got {loop!r} ({world} stage)")


def _evaluate(point, params, out: Path, world: str, controller: str, **options) -> dict:
    """`mowerlib.evaluate.run` into `out` with the point's protocol (and `n`); returns its
    summary as summary.json holds it."""
    from mowerlib.evaluate import run

    protocol = point.get("protocol", params.get("protocol", "paper90"))
    n = params.get("n")
    ev = run(protocol, world, controller, out_dir=out, n_trials=None if n is None else int(n),
             **options)  # fmt: skip
    return _as_written(ev.summary)


def stage_evaluate(point, params, inputs, out: Path) -> dict:
    """The closed loop (the kinematic world) with this point's agent (upstream,
    `params.agent` or `params.from_sweep`'s) or controller, detector (the same, or none),
    reality and `loop` (default, or the paper's plain one); returns its summary."""
    detector = _input_file(inputs, "detector", params, point)
    controller = point.get("controller", params.get("controller", "ddqn"))
    agent = (_agent_file(inputs, params, "evaluate", point) if controller == "ddqn"
             else controller)  # fmt: skip
    style = params.get("style", "field") if detector else None
    return _evaluate(point, params, out, "kinematic", agent,
                     seed=int(point.get("run_seed", _seed(point, params))),
                     reality=_reality_file(point, params, out), detector=detector or None,
                     style=style, control=_loop_control(point, params, "evaluate"))  # fmt: skip


def stage_perfect(point, params, inputs, out: Path) -> dict:
    """The upstream agent (or `params.agent`) in the training env with perfect readings, as
    notebook 02 checks it."""
    agent = _agent_file(inputs, params, "perfect", point)
    return _evaluate(point, params, out, "training", agent, seed=_seed(point, params))


def stage_mujoco(point, params, inputs, out: Path) -> dict:
    """The MuJoCo world (the held-out one) with this point's agent (upstream, or
    `params.agent`) or controller, the MuJoCo detector (`params.detector`, default the
    committed `results/detector-mujoco.pt`; "none": perfect readings), the reality, the
    ground's `bumps_m`, the physics `variation` (`mowerlib.world.mujoco.variations`) and the
    `loop` (as the evaluate stage's); the trials seeded by the point's seed; returns its
    summary."""
    from mowerlib.results import PROJECT_ROOT

    controller = point.get("controller", params.get("controller", "ddqn"))
    agent = _agent_file(inputs, params, "mujoco", point) if controller == "ddqn" else controller
    detector = params.get("detector", str(PROJECT_ROOT / "results" / "detector-mujoco.pt"))
    return _evaluate(point, params, out, "mujoco", agent,
                     seed=int(point.get("run_seed", _seed(point, params))),
                     reality=_reality_file(point, params, out),
                     detector=None if detector == "none" else detector,
                     bumps_m=float(point.get("bumps_m", params.get("bumps_m", 0.0))),
                     variation=point.get("variation", params.get("variation")),
                     control=_loop_control(point, params, "mujoco"))  # fmt: skip


STAGES: dict[str, Callable] = {
    "detector": stage_detector,
    "agent": stage_agent,
    "evaluate": stage_evaluate,
    "perfect": stage_perfect,
    "mujoco": stage_mujoco,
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
                  "floating_point_pins": current_pins(), "figures": figures}  # fmt: skip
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
