"""Docking trials: protocols (paper90, ...), one runner, Table I, and the files they write.

The pieces, each replaceable on its own so later work extends this runner instead of
writing another:

- a protocol: a named list of `Trial`s (start pose, repeat, seed), see `PROTOCOLS`;
- a policy: any callable observation(s) → action index(es) — a `Policy`, a classical
  controller, or a detector-in-the-loop wrapper;
- a runner: how trials are executed, see `RUNNERS` — `"vector"` steps all trials at once in
  the numpy vector env, `"single"` one `MowerDockingEnv` per trial (the path an image
  observation, a reality model or another transport plugs into);
- the metrics: Table I (max abs, MAE, RMSE of the final X, Y and θ offsets) and the success
  rate (the paper's: at the stop |X| < 4 cm and |θ| < 7°).

A trial ends when Y ≥ 1 m (the stop; with perfect readings observed and true Y agree), on a
failure (a marker left the image, the mower left the workspace) or at the time limit; the
final offsets are those of the true pose at that moment, the Y offset being final Y − 1 m.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mowerlib.control import ControlConfig, ControlLoop, RenderedCamera, TruthReader
from mowerlib.geometry import Geometry
from mowerlib.reality import REALITY_PRESETS, RealityConfig, SimulatedMower, mounted_camera
from mowerlib.results import write_json_atomic
from mowerlib.sim import DockingConfig, EndKind, MowerDockingEnv, MowerDockingVectorEnv

__all__ = [
    "Trial",
    "TrialResult",
    "PROTOCOLS",
    "RUNNERS",
    "protocol_trials",
    "paper90_trials",
    "run_protocol",
    "table1",
    "success_rate",
    "write_results",
    "evaluate_policy",
    "evaluate_agent",
    "LoopSetup",
    "TRANSPORTS",
    "random_trials",
    "describe_setup",
    "SUCCESS_X_CM",
    "SUCCESS_THETA_DEG",
    "TABLE1_ROWS",
    "TABLE1_COLUMNS",
]

SUCCESS_X_CM = 4.0  # the paper's success at the stop: |X| < 4 cm ...
SUCCESS_THETA_DEG = 7.0  # ... and |θ| < 7°
TABLE1_ROWS = ("max_abs", "mae", "rmse")
TABLE1_COLUMNS = ("x_cm", "y_cm", "theta_deg")
TRIAL_COLUMNS = (
    "trial",
    "repeat",
    "seed",
    "start_x_m",
    "start_y_m",
    "start_theta_deg",
    "final_x_m",
    "final_y_m",
    "final_theta_deg",
    "x_error_cm",
    "y_error_cm",
    "theta_error_deg",
    "steps",
    "end",
    "success",
)

PolicyFn = Callable[[np.ndarray], "int | np.ndarray"]


@dataclass(frozen=True)
class Trial:
    """One docking trial: start pose (m, m, degrees), which repeat, its own seed."""

    index: int
    start_x_m: float
    start_y_m: float
    start_theta_deg: float
    repeat: int
    seed: int


@dataclass(frozen=True)
class TrialResult:
    """How one trial ended: the true final pose and the offsets from the target."""

    trial: Trial
    final_x_m: float
    final_y_m: float
    final_theta_deg: float
    steps: int
    end: str  # "docked", "failed" or "time_limit"
    target_y_m: float = 1.0

    @property
    def x_error_cm(self) -> float:
        return 100.0 * self.final_x_m

    @property
    def y_error_cm(self) -> float:
        return 100.0 * (self.final_y_m - self.target_y_m)

    @property
    def theta_error_deg(self) -> float:
        return self.final_theta_deg

    @property
    def success(self) -> bool:
        return (
            self.end == "docked"
            and abs(self.x_error_cm) < SUCCESS_X_CM
            and abs(self.theta_error_deg) < SUCCESS_THETA_DEG
        )

    def row(self) -> dict:
        t = self.trial
        return {
            "trial": t.index,
            "repeat": t.repeat,
            "seed": t.seed,
            "start_x_m": t.start_x_m,
            "start_y_m": t.start_y_m,
            "start_theta_deg": t.start_theta_deg,
            "final_x_m": self.final_x_m,
            "final_y_m": self.final_y_m,
            "final_theta_deg": self.final_theta_deg,
            "x_error_cm": self.x_error_cm,
            "y_error_cm": self.y_error_cm,
            "theta_error_deg": self.theta_error_deg,
            "steps": self.steps,
            "end": self.end,
            "success": int(self.success),
        }


# ---------------------------------------------------------------------- protocols
PAPER90_X_M = (-0.2, 0.0, 0.2)
PAPER90_Y_M = (-0.2, 0.0, 0.2)
PAPER90_THETA_DEG = (-30.0, -15.0, 0.0, 15.0, 30.0)
PAPER90_REPEATS = 2


def paper90_trials(seed: int = 0) -> list[Trial]:
    """The paper's 90 trials: every (X, Y, θ) of the 3 × 3 × 5 grid, twice; each trial gets
    its own seed (seed·1000 + trial index), used by any randomness a runner adds."""
    trials = []
    for x in PAPER90_X_M:
        for y in PAPER90_Y_M:
            for th in PAPER90_THETA_DEG:
                for rep in range(PAPER90_REPEATS):
                    i = len(trials)
                    trials.append(Trial(i, x, y, th, rep, seed * 1000 + i))
    return trials


RANDOM_TRIALS = 100  # default N of the random protocols


def random_trials(seed: int = 0, n: int = RANDOM_TRIALS, wide: bool = False) -> list[Trial]:
    """N starts drawn from the paper's distribution (X, Y ~ U(−0.2, 0.2) m, θ ~ U(−30, 30)°),
    or with `wide` from a wider one (|X| ≤ 0.3 m, Y ∈ [−0.3, 0.3] m, |θ| ≤ 40°)."""
    rng = np.random.default_rng([seed, 11, int(wide)])
    if wide:
        low, high = (-0.3, -0.3, -40.0), (0.3, 0.3, 40.0)
    else:
        low, high = (-0.2, -0.2, -30.0), (0.2, 0.2, 30.0)
    poses = rng.uniform(low, high, size=(n, 3))
    return [Trial(i, float(x), float(y), float(t), 0, seed * 1000 + i)
            for i, (x, y, t) in enumerate(poses)]  # fmt: skip


PROTOCOLS: dict[str, Callable[..., list[Trial]]] = {
    "paper90": paper90_trials,
    "random": random_trials,
    "random-wide": lambda seed, n=RANDOM_TRIALS: random_trials(seed, n, wide=True),
}
"""Protocol name → function(seed[, n]) → trials. Add an entry to add a protocol."""


def protocol_trials(protocol: str, seed: int = 0, n: int | None = None) -> list[Trial]:
    """The trials of a named protocol; a clear error for an unknown name. `n` sets the number
    of starts of the random protocols (the paper90 grid is fixed)."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; known protocols: {sorted(PROTOCOLS)}")
    if n is not None:
        if protocol == "paper90":
            raise ValueError("the paper90 protocol has exactly 90 trials; n applies to random ones")
        if n < 1:
            raise ValueError(f"n must be ≥ 1 trials, got {n}")
        return PROTOCOLS[protocol](seed, n)
    return PROTOCOLS[protocol](seed)


# ---------------------------------------------------------------------- runners
_END_NAMES = {EndKind.DOCKED: "docked", EndKind.FAILED: "failed"}


def _run_vector(
    policy_fn: PolicyFn, trials: list[Trial], docking: DockingConfig, max_steps: int
) -> list[TrialResult]:
    """All trials at once in the vector env; each sub-env's first episode is its trial."""
    n = len(trials)
    venv = MowerDockingVectorEnv(num_envs=n, max_episode_steps=max_steps, config=docking)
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
    policy_fn: PolicyFn, trials: list[Trial], docking: DockingConfig, max_steps: int
) -> list[TrialResult]:
    """One `MowerDockingEnv` per trial, one observation at a time."""
    results = []
    env = MowerDockingEnv(config=docking)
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


TRANSPORTS = ("inproc", "mqtt")


@dataclass(frozen=True)
class LoopSetup:
    """How the closed-loop runner sees and moves the mower (the "hardware" of the trials)."""

    detector: Any = None  # a MarkerDetector (or weights path); None: perfect readings
    style: str = "field"  # camera image style when a detector is in the loop
    reality: RealityConfig = field(default_factory=lambda: REALITY_PRESETS["default"])
    control: ControlConfig = field(default_factory=ControlConfig)
    transport: str = "inproc"  # "inproc", or "mqtt" (lockstep through a real Mosquitto)
    broker: str | None = None  # HOST:PORT of a broker with a lockstep node; None: start one

    def __post_init__(self) -> None:
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got {self.transport!r}")
        if self.style not in ("sim", "field"):
            raise ValueError(f"style must be 'sim' or 'field', got {self.style!r}")


_LOOP_ENDS = {"observed_y": "docked", "markers_lost": "failed", "max_steps": "time_limit"}


def _run_loop(
    policy: Any, trials: list[Trial], docking: DockingConfig, max_steps: int,
    setup: LoopSetup | None = None, run_seed: int = 0,
) -> list[TrialResult]:  # fmt: skip
    """The closed loop (`mowerlib.control`) per trial: the camera as installed (a mounting
    error drawn once per run from `run_seed`), the detector or perfect readings, the reality
    model's mower (seeded per trial), in process or over MQTT. The final pose is where the
    mower comes to rest after the stop."""
    from mowerlib.detect.infer import MarkerDetector

    setup = setup or LoopSetup()
    detector = setup.detector
    if isinstance(detector, str | os.PathLike):
        detector = MarkerDetector.load(detector)
    reality = setup.reality
    installed = mounted_camera(docking.geometry, reality, np.random.default_rng([run_seed, 7]))
    control = ControlConfig(**{**setup.control.__dict__, "max_steps": max_steps,
                               "dt_s": docking.dt_s})  # fmt: skip
    geometry = Geometry(docking.geometry)  # what the software assumes
    target_y = float(geometry.target_pose[1])
    rig = None
    if setup.transport == "mqtt":
        from mowerlib.mqtt.lockstep import LockstepRig

        rig = LockstepRig.for_broker(setup.broker) if setup.broker else LockstepRig()
        rig.__enter__()
    results = []
    try:
        for t in trials:
            start = (t.start_x_m, t.start_y_m, math.radians(t.start_theta_deg))
            loop = ControlLoop(policy, docking.action_array, geometry, detector, control)
            if detector is not None:
                camera = RenderedCamera(setup.style, installed, seed=t.seed,
                                        image_noise_sigma=reality.image_noise_sigma)  # fmt: skip
                truth = None
            else:
                camera, truth = None, TruthReader(installed, reality, seed=t.seed)
            if rig is not None:
                out = rig.run(loop, start, reality, t.seed, camera=camera, truth=truth)
            else:
                mower = SimulatedMower(start, reality, docking.dt_s, np.random.default_rng(t.seed))
                from mowerlib.control import run_closed_loop

                out = run_closed_loop(loop, mower, camera=camera, truth=truth)
            x, y, th = out.final_pose
            end = _LOOP_ENDS.get(out.reason, out.reason)
            moves = out.steps - 1  # frames seen, less the last one that decided the stop
            results.append(TrialResult(t, x, y, math.degrees(th), moves, end, target_y))
    finally:
        if rig is not None:
            rig.__exit__(None, None, None)
    return results


RUNNERS: dict[str, Callable[..., list[TrialResult]]] = {
    "vector": _run_vector,
    "single": _run_single,
    "loop": _run_loop,
}
"""Runner name → function(policy, trials, docking_config, max_steps[, setup, run_seed]) →
results. "vector" and "single" step the training env with perfect readings and stop on the
true Y; "loop" runs the closed loop (detector, reality model, observed-Y stop, transports)."""


def run_protocol(
    policy_fn: PolicyFn,
    protocol: str = "paper90",
    *,
    seed: int = 0,
    docking_config: DockingConfig | None = None,
    runner: str = "vector",
    max_steps: int = 300,
    setup: LoopSetup | None = None,
    n_trials: int | None = None,
) -> list[TrialResult]:
    """Run every trial of `protocol` with `policy_fn` (observation(s) → action index(es);
    the `"vector"` runner passes a batch (N, 12), `"single"` one observation (12,)); the
    `"loop"` runner takes a policy object (`act`, and `q_values` if it has them) and `setup`."""
    if runner not in RUNNERS:
        raise ValueError(f"unknown runner {runner!r}; known runners: {sorted(RUNNERS)}")
    trials = protocol_trials(protocol, seed, n_trials)
    docking = docking_config if docking_config is not None else DockingConfig()
    if runner == "loop":
        return _run_loop(policy_fn, trials, docking, max_steps, setup, run_seed=seed)
    if setup is not None:
        raise ValueError(f"setup applies to the 'loop' runner only, not {runner!r}")
    return RUNNERS[runner](policy_fn, trials, docking, max_steps)


# ---------------------------------------------------------------------- metrics
def table1(results: list[TrialResult]) -> dict[str, dict[str, float]]:
    """Table I of the paper: rows max_abs, mae, rmse × columns x_cm, y_cm, theta_deg, over
    every trial (a failed trial counts with its offsets where it ended)."""
    errors = {
        "x_cm": np.array([r.x_error_cm for r in results]),
        "y_cm": np.array([r.y_error_cm for r in results]),
        "theta_deg": np.array([r.theta_error_deg for r in results]),
    }
    table: dict[str, dict[str, float]] = {row: {} for row in TABLE1_ROWS}
    for col, e in errors.items():
        table["max_abs"][col] = float(np.max(np.abs(e)))
        table["mae"][col] = float(np.mean(np.abs(e)))
        table["rmse"][col] = float(np.sqrt(np.mean(e**2)))
    return table


def success_rate(results: list[TrialResult]) -> float:
    return float(np.mean([r.success for r in results]))


def write_results(
    results: list[TrialResult], out_dir: str | os.PathLike, extra: dict | None = None
) -> dict:
    """Write trials.csv, table1.csv and summary.json into `out_dir`; return the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(out / "trials.csv", TRIAL_COLUMNS, [r.row() for r in results])
    table = table1(results)
    _write_csv(
        out / "table1.csv",
        ("error",) + TABLE1_COLUMNS,
        [{"error": row, **table[row]} for row in TABLE1_ROWS],
    )
    summary = {
        "success_rate": success_rate(results),
        "n_trials": len(results),
        "n_success": int(sum(r.success for r in results)),
        "ends": {e: sum(r.end == e for r in results) for e in ("docked", "failed", "time_limit")},
        "mean_steps": float(np.mean([r.steps for r in results])),
        "table1": table,
        **(extra or {}),
    }
    write_json_atomic(out / "summary.json", summary)
    return summary


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
            )
    os.replace(tmp, path)


# ---------------------------------------------------------------------- entry points
def evaluate_policy(
    policy_fn: PolicyFn,
    protocol: str = "paper90",
    out_dir: str | os.PathLike | None = None,
    *,
    seed: int = 0,
    docking_config: DockingConfig | None = None,
    runner: str = "vector",
    setup: LoopSetup | None = None,
    n_trials: int | None = None,
    figures_dir: str | os.PathLike | None = None,
    label: str = "",
    extra: dict | None = None,
) -> dict:
    """`run_protocol`, then the summary; with `out_dir` also the files (trials.csv,
    table1.csv, table1.md, table1.tex beside the paper's, summary.json) and Fig. 6 (into
    `figures_dir`, default `out_dir`)."""
    results = run_protocol(policy_fn, protocol, seed=seed, docking_config=docking_config,
                           runner=runner, setup=setup, n_trials=n_trials)  # fmt: skip
    info = {"protocol": protocol, "seed": seed, "runner": runner, **(extra or {})}
    if setup is not None:
        info["setup"] = describe_setup(setup)
    if out_dir is None:
        table = table1(results)
        return {"success_rate": success_rate(results), "n_trials": len(results),
                "table1": table, **info}  # fmt: skip
    from mowerlib.report import draw_fig6, table1_latex, table1_markdown

    summary = write_results(results, out_dir, info)
    out = Path(out_dir)
    (out / "table1.md").write_text(table1_markdown(summary["table1"], label or protocol))
    (out / "table1.tex").write_text(table1_latex(summary["table1"], label or protocol))
    fig_dir = Path(figures_dir) if figures_dir is not None else out
    name = f"fig6_{label}.png" if label else "fig6.png"
    draw_fig6([r.row() for r in results], fig_dir / name, title=label)
    return summary


def describe_setup(setup: LoopSetup) -> dict:
    """A JSON-ready description of a `LoopSetup` (the detector by its path when it has one)."""
    import dataclasses

    detector = setup.detector
    if detector is not None and not isinstance(detector, str | os.PathLike):
        detector = getattr(detector, "path", type(detector).__name__)
    return {
        "detector": str(detector) if detector is not None else None,
        "readings": "detector on rendered frames" if detector is not None else "perfect",
        "style": setup.style if detector is not None else None,
        "reality": dataclasses.asdict(setup.reality),
        "control": dataclasses.asdict(setup.control),
        "transport": setup.transport,
    }


def evaluate_agent(
    agent_path: str | os.PathLike,
    protocol: str = "paper90",
    out_dir: str | os.PathLike | None = None,
    seed: int = 0,
    runner: str | None = None,
    setup: LoopSetup | None = None,
    n_trials: int | None = None,
    figures_dir: str | os.PathLike | None = None,
    label: str = "",
) -> dict:
    """Load a trained agent and run `protocol` on the task it was trained on. Without a
    `setup`: perfect readings in the training env (runner "vector"); with one: the closed loop
    (runner "loop": detector, reality model, observed-Y stop, transport). Writes the files
    into `out_dir` when given."""
    from mowerlib.agent.checkpoint import Policy

    policy = Policy.load(agent_path)
    docking = policy.docking_config
    env_obs_size = MowerDockingVectorEnv(1, config=docking).single_observation_space.shape[0]
    policy.check_compatible(docking.action_array, env_obs_size)
    runner = runner or ("loop" if setup is not None else "vector")
    what = describe_setup(setup)["readings"] if setup is not None else "perfect"
    return evaluate_policy(
        policy if runner == "loop" else policy.act,
        protocol,
        out_dir,
        seed=seed,
        docking_config=docking,
        runner=runner,
        setup=setup,
        n_trials=n_trials,
        figures_dir=figures_dir,
        label=label,
        extra={"agent": str(agent_path), "observation": what},
    )
