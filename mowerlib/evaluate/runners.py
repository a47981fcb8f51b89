"""Runners: how the trials of a protocol are executed, all with one signature and all
reached through `RUNNERS` (`run_protocol` looks the runner up there, whatever it is).

    runner(policy, trials, docking, max_steps, setup, run_seed) -> [TrialResult]

- `"vector"`: every trial at once in the numpy vector env (perfect readings, true-Y stop);
  `policy` maps a batch of observations (N, 12) to action indices (N,).
- `"single"`: one `MowerDockingEnv` per trial (the same task one observation at a time).
- `"loop"`: the closed loop (`mowerlib.control`) per trial: the camera as installed (a
  mounting error drawn once per run from `run_seed`), the detector on rendered frames or
  perfect readings, the reality model's mower (seeded per trial), in process or over MQTT
  through a lockstep rig; `policy` is an object with `act` (and `q_values` if it has them).
  In process the trials are stepped together, one detector batch per control period
  (`drive_together`); `"loop-serial"` runs them one at a time (the same trials, bit for bit).

A trial ends when Y ≥ 1 m (with perfect readings observed and true Y agree), on a failure (a
marker left the image, the mower left the workspace) or at the time limit; the final offsets
are those of the true pose at that moment (for the loop: where the mower comes to rest after
the stop), the Y offset being final Y − 1 m.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from mowerlib.control import ControlLoop, run_closed_loop
from mowerlib.control.loop import drive_together
from mowerlib.core import MAX_EPISODE_STEPS, DockingConfig, EndKind, policy_commands
from mowerlib.evaluate.metrics import TrialResult
from mowerlib.evaluate.pool import run_in_workers, worker_count
from mowerlib.evaluate.protocols import Trial, protocol_trials
from mowerlib.evaluate.setup import (
    TRANSPORTS,
    LoopSetup,
    installed_camera,
    lockstep_rig,
    loop_sensor,
    trial_dynamics,
)
from mowerlib.reality import SimulatedMower, placed_start

__all__ = ["LoopSetup", "TRANSPORTS", "RUNNERS", "PolicyFn", "run_protocol", "loop_sensor",
           "installed_camera", "lockstep_rig"]  # fmt: skip

PolicyFn = Callable[[np.ndarray], "int | np.ndarray"]
Runner = Callable[..., list[TrialResult]]
_END_NAMES = {EndKind.DOCKED: "docked", EndKind.FAILED: "failed"}
_LOOP_ENDS = {"observed_y": "docked", "markers_lost": "failed", "max_steps": "time_limit"}


def _no_setup(name: str, setup: LoopSetup | None) -> None:
    if setup is not None:
        raise ValueError(f"setup applies to the 'loop' runner only, not {name!r}")


def _run_vector(
    policy_fn: PolicyFn, trials: list[Trial], docking: DockingConfig, max_steps: int,
    setup: LoopSetup | None = None, run_seed: int = 0,
) -> list[TrialResult]:  # fmt: skip
    """All trials at once in the vector env; each sub-env's first episode is its trial."""
    from mowerlib.sim import MowerDockingVectorEnv

    _no_setup("vector", setup)
    n = len(trials)
    venv = MowerDockingVectorEnv(num_envs=n, max_episode_steps=max_steps, config=docking,
                                 observation_commands=policy_commands(policy_fn))  # fmt: skip
    poses = [(t.start_x_m, t.start_y_m, t.start_theta_deg) for t in trials]
    obs, _ = venv.reset(seed=trials[0].seed if trials else 0, options={"pose": poses})
    target_y = float(venv.geometry.target_pose[1])
    final = np.full((n, 3), np.nan)
    steps = np.zeros(n, dtype=int)
    ends = [""] * n
    running = np.ones(n, dtype=bool)
    for _ in range(max_steps):
        actions = np.asarray(policy_fn(obs), dtype=np.int64).reshape(n)
        obs, _, terminated, truncated, info = venv.step(actions)
        done = (terminated | truncated) & running
        for i in np.flatnonzero(done):
            final[i] = info["final_pose"][i]
            steps[i] = info["episode_steps"][i]
            ends[i] = _END_NAMES.get(int(info["end_kind"][i]), "time_limit")
        running &= ~done
        if not running.any():
            break
    return [
        TrialResult(
            t, final[i, 0], final[i, 1], math.degrees(final[i, 2]), int(steps[i]), ends[i], target_y
        )  # fmt: skip
        for i, t in enumerate(trials)
    ]


def _run_single(
    policy_fn: PolicyFn, trials: list[Trial], docking: DockingConfig, max_steps: int,
    setup: LoopSetup | None = None, run_seed: int = 0,
) -> list[TrialResult]:  # fmt: skip
    """One `MowerDockingEnv` per trial, one observation at a time."""
    from mowerlib.sim import MowerDockingEnv

    _no_setup("single", setup)
    results = []
    env = MowerDockingEnv(config=docking, observation_commands=policy_commands(policy_fn))
    target_y = float(env.geometry.target_pose[1])
    for t in trials:
        obs, info = env.reset(
            seed=t.seed, options={"pose": (t.start_x_m, t.start_y_m, t.start_theta_deg)}
        )
        end = "time_limit"
        steps = 0
        for steps in range(1, max_steps + 1):  # noqa: B007  (steps is read after the loop)
            obs, _, terminated, _, info = env.step(int(policy_fn(obs)))
            if terminated:
                end = _END_NAMES[int(info["end_kind"])]
                break
        x, y, th = info["pose"]
        results.append(TrialResult(t, x, y, math.degrees(th), steps, end, target_y))
    return results


def _run_loop(
    policy: Any, trials: list[Trial], docking: DockingConfig, max_steps: int,
    setup: LoopSetup | None = None, run_seed: int = 0, *, together: bool = True,
) -> list[TrialResult]:  # fmt: skip
    """The closed loop per trial (see the module doc); the final pose is where the mower
    comes to rest after the stop. In process the trials are stepped together
    (`drive_together`: one detector batch per control period, the same trials bit for bit);
    over MQTT, or with `together=False` (runner "loop-serial", the reference), one at a time.
    Stepped together, the trials are spread over `worker_count` processes (`setup.workers`)."""
    setup = setup or LoopSetup()
    workers = worker_count(setup, len(trials), policy) if together else 1
    if workers > 1:
        return run_in_workers(_run_loop, workers, policy, trials, docking, max_steps, setup,
                              run_seed)  # fmt: skip
    detector = setup.detector
    if isinstance(detector, str | os.PathLike):
        from mowerlib.detect.infer import MarkerDetector

        detector = MarkerDetector.load(detector)
    reality = setup.reality
    installed, geometry, training = installed_camera(setup, docking.geometry, run_seed)
    control = dataclasses.replace(setup.control, max_steps=max_steps, dt_s=docking.dt_s)
    target_y = float(geometry.target_pose[1])

    def loop() -> ControlLoop:
        return ControlLoop(policy, docking.action_array, geometry, detector, control, training)

    def mower(t: Trial) -> SimulatedMower:
        return SimulatedMower(placed_start(t, reality), reality, docking.dt_s,
                              np.random.default_rng(t.seed),
                              dynamics=trial_dynamics(setup, t.seed))  # fmt: skip

    outcomes = []
    with lockstep_rig(setup) as rig:
        if rig is None and together:
            read = getattr(detector, "readings_batch", None)
            outcomes = drive_together([loop() for _ in trials], [mower(t) for t in trials],
                                      [loop_sensor(setup, installed, t.seed) for t in trials],
                                      read)  # fmt: skip
        for t in trials if rig is not None or not together else ():
            sensor = loop_sensor(setup, installed, t.seed)
            if rig is not None:
                outcomes.append(rig.run(loop(), placed_start(t, reality), reality, t.seed, sensor))
            else:
                outcomes.append(run_closed_loop(loop(), mower(t), sensor))
    results = []
    for t, out in zip(trials, outcomes, strict=True):
        x, y, th = out.final_pose
        end = _LOOP_ENDS.get(out.reason, out.reason)
        moves = out.steps - 1  # frames seen, less the last one that decided the stop
        results.append(TrialResult(t, x, y, math.degrees(th), moves, end, target_y))
    return results


def _run_loop_serial(*args, **kwargs) -> list[TrialResult]:
    """The closed loop one trial at a time (the reference the stepped-together runs equal)."""
    return _run_loop(*args, **kwargs, together=False)


class _Runners(dict):
    """Runner name → runner; a value given as "module:function" is imported when first looked
    up, so a runner built on this module's setup (the MuJoCo world's, `evaluate.mujoco`) is
    reachable in a fresh process without importing it first, and without an import cycle."""

    def __getitem__(self, name: str) -> Runner:
        value = super().__getitem__(name)
        if isinstance(value, str):
            module, attr = value.split(":")
            value = getattr(importlib.import_module(module), attr)
            self[name] = value
        return value

    def get(self, name, default=None):
        return self[name] if name in self else default


RUNNERS: dict[str, Runner] = _Runners({
    "vector": _run_vector,
    "single": _run_single,
    "loop": _run_loop,
    "loop-serial": _run_loop_serial,
    "mujoco": "mowerlib.evaluate.mujoco:run_mujoco",
    "mujoco-serial": "mowerlib.evaluate.mujoco:run_mujoco_serial",
})  # fmt: skip
"""Runner name → runner(policy, trials, docking, max_steps, setup, run_seed) → results."""


def run_protocol(
    policy_fn: PolicyFn,
    protocol: str = "paper90",
    *,
    seed: int = 0,
    docking_config: DockingConfig | None = None,
    runner: str = "vector",
    max_steps: int = MAX_EPISODE_STEPS,
    setup: LoopSetup | None = None,
    n_trials: int | None = None,
) -> list[TrialResult]:
    """Run every trial of `protocol` (seeded by `seed`) with the named runner; see
    `RUNNERS` for what each takes as the policy."""
    if runner not in RUNNERS:
        raise ValueError(f"unknown runner {runner!r}; known runners: {sorted(RUNNERS)}")
    trials = protocol_trials(protocol, seed, n_trials)
    docking = docking_config if docking_config is not None else DockingConfig()
    return RUNNERS[runner](policy_fn, trials, docking, max_steps, setup, seed)
