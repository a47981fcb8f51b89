"""`mowerlib evaluate --world mujoco`: the protocol's trials in the MuJoCo world, with the
agent trained in the kinematic simulator (or the P-controller), Table I and Fig. 6 written
as for the other worlds, and the world's description and wall clock in `world.json`.

The loop is configured for the latency of the system it runs on, as `evaluate` does for
the kinematic world: here the world's command latency (`MujocoWorldConfig`), not the
reality model's. No setting here was chosen by looking at MuJoCo trials.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from mowerlib.control import ControlConfig
from mowerlib.reality import load_reality
from mowerlib.world.mujoco.config import MujocoWorldConfig, SceneConfig
from mowerlib.world.mujoco.runner import MujocoSetup, describe_mujoco

__all__ = ["mujoco_setup", "evaluate_in_mujoco", "evaluate_cli"]


def mujoco_setup(
    detector=None, reality: str = "default", bumps_m: float = 0.0,
    control: ControlConfig | None = None, scene: SceneConfig | None = None,
    install=None, camera=None, transport: str = "inproc", broker: str | None = None,
) -> MujocoSetup:  # fmt: skip
    """The setup of a MuJoCo evaluation: flat ground, or bumps of `bumps_m` peak height;
    `install` / `camera`: the camera as installed and what the software knows of it (as
    `LoopSetup`'s, `GeometryConfig`s); `transport="mqtt"`: the mower node hosts the physics,
    through a private Mosquitto (or the lockstep node at `broker`)."""
    world = MujocoWorldConfig(bumps_amplitude_m=bumps_m)
    control = control or ControlConfig(assumed_latency_steps=world.command_latency_steps)
    return MujocoSetup(detector=detector, reality=load_reality(reality), control=control,
                       install=install, camera=camera, world=world,
                       scene=scene or SceneConfig(), transport=transport,
                       broker=broker)  # fmt: skip


def evaluate_in_mujoco(
    setup: MujocoSetup, out: str | Path | None, *, agent: str | Path | None = None,
    controller: str = "ddqn", protocol: str = "paper90", seed: int = 0,
    n_trials: int | None = None, label: str = "", figures_dir: str | Path | None = None,
) -> dict:  # fmt: skip
    """Run `protocol` in the MuJoCo world with the agent (or `controller="p-controller"`);
    with `out`, the files of `evaluate_policy` plus `world.json`. Returns the summary, with
    `wall_s` the trials' wall clock."""
    from mowerlib.evaluate import evaluate_agent, evaluate_policy

    start, cpu = time.perf_counter(), time.process_time()
    if controller == "ddqn":
        if agent is None:
            raise ValueError("an agent checkpoint is required for controller 'ddqn'")
        summary = evaluate_agent(agent, protocol, out, seed=seed, runner="mujoco",
                                 setup=setup, n_trials=n_trials, figures_dir=figures_dir,
                                 label=label)  # fmt: skip
    elif controller == "p-controller":
        from mowerlib.baselines import PController
        from mowerlib.core import DockingConfig

        docking = DockingConfig()
        summary = evaluate_policy(PController(docking.action_array), protocol, out, seed=seed,
                                  docking_config=docking, runner="mujoco", setup=setup,
                                  n_trials=n_trials, figures_dir=figures_dir, label=label,
                                  extra={"controller": "p-controller"})  # fmt: skip
    else:
        raise ValueError(f"controller must be 'ddqn' or 'p-controller', got {controller!r}")
    summary["wall_s"] = time.perf_counter() - start
    summary["cpu_s"] = time.process_time() - cpu  # this process's, the renderer's threads too
    if out is not None:
        world = {**describe_mujoco(setup), "n_trials": summary["n_trials"],
                 "wall_s": summary["wall_s"], "cpu_s": summary["cpu_s"]}  # fmt: skip
        (Path(out) / "world.json").write_text(json.dumps(world, indent=2) + "\n")
    return summary


def evaluate_cli(args) -> int:
    """The `--world mujoco` branch of `mowerlib evaluate` (its arguments as parsed)."""
    install = camera = None
    if getattr(args, "install", None) or getattr(args, "camera_file", None):
        from mowerlib.control.calibration import apply_install, load_camera_file
        from mowerlib.geometry import GeometryConfig

        install = apply_install(GeometryConfig(), args.install) if args.install else None
        camera = load_camera_file(args.camera_file) if args.camera_file else None
    setup = mujoco_setup(args.detector, args.reality, args.bumps_m, install=install,
                         camera=camera, transport=args.transport,
                         broker=getattr(args, "broker", None))  # fmt: skip
    summary = evaluate_in_mujoco(setup, args.out, agent=args.agent, controller=args.controller,
                                 protocol=args.protocol, seed=args.seed, n_trials=args.n,
                                 label=args.label or "")  # fmt: skip
    t = summary["table1"]
    print(f"MuJoCo world: {summary['n_trials']} trials, success {summary['success_rate']:.1%}, "
          f"{summary['wall_s']:.0f} s")  # fmt: skip
    for row in ("max_abs", "mae", "rmse"):
        print(f"  {row:8s} X {t[row]['x_cm']:.3f} cm  Y {t[row]['y_cm']:.3f} cm  "
              f"θ {t[row]['theta_deg']:.3f}°")  # fmt: skip
    print(f"wrote trials.csv, table1.csv, table1.md, table1.tex, summary.json, world.json to "
          f"{args.out}")  # fmt: skip
    return 0
