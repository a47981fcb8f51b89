"""`run`: the one way to run a protocol's trials — a world × a transport × a behaviour.

    from mowerlib.evaluate import run
    ev = run("paper90", "kinematic", "results/agent.pt", reality="default",
             detector="results/detector-field.pt", out_dir="results/scratch/eval")
    ev.summary["table1"], ev.trials[0]

The CLI (`mowerlib evaluate`), the sweeps' stages, the benchmarks and the notebooks call it;
underneath it is `run_protocol` with the world's runner (or the docking behaviour's
trials), then the summary and, with `out_dir`, the files (trials.csv, table1.*, summary.json,
Fig. 6; docking.csv for the behaviour; world.json for MuJoCo).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mowerlib.core import MAX_EPISODE_STEPS, DockingConfig
from mowerlib.evaluate.api import control_for, summarize
from mowerlib.evaluate.metrics import TrialResult
from mowerlib.evaluate.runners import run_protocol
from mowerlib.evaluate.worlds import World, check_combination, make_world
from mowerlib.evaluate.writers import describe_setup

__all__ = ["Evaluation", "run", "P_CONTROLLER"]

P_CONTROLLER = "p-controller"
LOOP_RUNNERS = ("loop", "loop-serial")  # runners that take the policy object itself


@dataclass
class Evaluation:
    """What `run` returns: the trials (row for row), the summary (as written to
    summary.json), and for the docking behaviour its per-trial records."""

    world: str
    transport: str
    behaviour: str
    trials: list[TrialResult]
    summary: dict
    docking: list | None = None

    def __getitem__(self, key: str) -> Any:  # ev["table1"]: the summary's
        return self.summary[key]


def _controller(controller) -> tuple[Any, DockingConfig, str | None, dict]:
    """(policy, its DockingConfig, the agent's path or None, the summary's extra)."""
    if isinstance(controller, str) and controller == P_CONTROLLER:
        from mowerlib.baselines import PController

        docking = DockingConfig()
        return PController(docking.action_array), docking, None, {"controller": P_CONTROLLER}
    if isinstance(controller, str | os.PathLike):
        from mowerlib.agent.checkpoint import Policy

        policy = Policy.load(controller)  # checks its table and its observation's size
        return policy, policy.docking_config, str(controller), {"agent": str(controller)}
    return controller, getattr(controller, "docking_config", DockingConfig()), None, {}


def run(
    protocol: str = "paper90",
    world: str | World = "kinematic",
    controller: Any = "results/agent.pt",
    *,
    transport: str = "inproc",
    behaviour: str | None = None,
    seed: int = 0,
    n_trials: int | None = None,
    out_dir: str | os.PathLike | None = None,
    label: str = "",
    figures_dir: str | os.PathLike | None = None,
    broker: str | None = None,
    latency_compensation: str = "auto",
    behaviour_config=None,
    extra: dict | None = None,
    **world_options,
) -> Evaluation:
    """Run `protocol` (seeded by `seed`) in `world` (a name of `WORLDS`, with
    `world_options` for `make_world`, or a `World`) with `controller` (an agent checkpoint,
    "p-controller", or a policy object) over `transport`; `behaviour` "dock" runs the
    docking behaviour around the loop (`behaviour_config`: its `BehaviourConfig`, default
    the defaults). The loop's latency settings come from `latency_compensation` unless
    `control` is given. A combination the world does not offer is refused, naming it."""
    behaviour = behaviour or "approach"
    given_control = world_options.get("control") is not None
    world = make_world(world, **world_options) if isinstance(world, str) else world
    check_combination(world, transport, behaviour)
    policy, docking, agent, info_extra = _controller(controller)
    info_extra = {**info_extra, **(extra or {})}
    setup = world.setup
    if setup is not None:
        if not given_control:
            setup = dataclasses.replace(setup, control=control_for(
                agent, world.latency_steps, latency_compensation))  # fmt: skip
        setup = dataclasses.replace(setup, transport=transport, broker=broker)
    start, cpu = time.perf_counter(), time.process_time()
    if behaviour == "dock":
        from mowerlib.evaluate.docking import run_docking_trials, summarize_docking

        behaviour_config = behaviour_config or _behaviour_config()
        trials = run_docking_trials(policy, protocol, seed=seed, docking=docking, setup=setup,
                                    n_trials=n_trials, behaviour=behaviour_config)  # fmt: skip
        summary = summarize_docking(trials, protocol, out_dir, seed=seed, setup=setup,
                                    behaviour=behaviour_config, extra=info_extra)
        return Evaluation(world.name, transport, behaviour, [d.result for d in trials], summary,
                          trials)  # fmt: skip
    if agent is not None:  # the record of what the agent observed
        info_extra["observation"] = (describe_setup(setup)["readings"] if setup is not None
                                     else "perfect")  # fmt: skip
    # an agent goes to a runner other than "loop" as its act function (the rule the records
    # were made with, so they stay byte for byte); a policy object as it is
    as_function = setup is None or (agent is not None and world.runner not in LOOP_RUNNERS)
    act = policy.act if as_function and hasattr(policy, "act") else policy  # or a function
    results = run_protocol(act, protocol, seed=seed,
                           docking_config=docking, runner=world.runner,
                           max_steps=MAX_EPISODE_STEPS, setup=setup,
                           n_trials=n_trials)  # fmt: skip
    info = {"protocol": protocol, "seed": seed, "runner": world.runner, **info_extra}
    summary = summarize(results, info, setup, out_dir, figures_dir=figures_dir, label=label)
    if world.name == "mujoco":
        _mujoco_record(world, summary, out_dir, start, cpu)
    return Evaluation(world.name, transport, behaviour, results, summary)


def _behaviour_config():
    from mowerlib.control.behaviour import BehaviourConfig

    return BehaviourConfig()


def _mujoco_record(world: World, summary: dict, out_dir, start: float, cpu: float) -> None:
    """The MuJoCo world's wall clock and CPU time (this process's, the renderer's threads
    too) in the summary, and its description in world.json."""
    from mowerlib.evaluate.mujoco import describe_mujoco

    summary["wall_s"] = time.perf_counter() - start
    summary["cpu_s"] = time.process_time() - cpu
    if out_dir is not None:
        record = {**describe_mujoco(world.setup), "n_trials": summary["n_trials"],
                  "wall_s": summary["wall_s"], "cpu_s": summary["cpu_s"]}  # fmt: skip
        (Path(out_dir) / "world.json").write_text(json.dumps(record, indent=2) + "\n")
