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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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


PROTOCOLS: dict[str, Callable[[int], list[Trial]]] = {"paper90": paper90_trials}
"""Protocol name → function(seed) → trials. Add an entry to add a protocol."""


def protocol_trials(protocol: str, seed: int = 0) -> list[Trial]:
    """The trials of a named protocol; a clear error for an unknown name."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; known protocols: {sorted(PROTOCOLS)}")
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


RUNNERS: dict[str, Callable[..., list[TrialResult]]] = {
    "vector": _run_vector,
    "single": _run_single,
}
"""Runner name → function(policy_fn, trials, docking_config, max_steps) → results."""


def run_protocol(
    policy_fn: PolicyFn,
    protocol: str = "paper90",
    *,
    seed: int = 0,
    docking_config: DockingConfig | None = None,
    runner: str = "vector",
    max_steps: int = 300,
) -> list[TrialResult]:
    """Run every trial of `protocol` with `policy_fn` (observation(s) → action index(es);
    the `"vector"` runner passes a batch (N, 12), `"single"` one observation (12,))."""
    if runner not in RUNNERS:
        raise ValueError(f"unknown runner {runner!r}; known runners: {sorted(RUNNERS)}")
    trials = protocol_trials(protocol, seed)
    docking = docking_config if docking_config is not None else DockingConfig()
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
    extra: dict | None = None,
) -> dict:
    """`run_protocol`, then the summary (and the files, when `out_dir` is given)."""
    results = run_protocol(
        policy_fn, protocol, seed=seed, docking_config=docking_config, runner=runner
    )
    info = {"protocol": protocol, "seed": seed, "runner": runner, **(extra or {})}
    if out_dir is not None:
        return write_results(results, out_dir, info)
    table = table1(results)
    return {"success_rate": success_rate(results), "n_trials": len(results), "table1": table,
            **info}  # fmt: skip


def evaluate_agent(
    agent_path: str | os.PathLike,
    protocol: str = "paper90",
    out_dir: str | os.PathLike | None = None,
    seed: int = 0,
    runner: str = "vector",
) -> dict:
    """Load a trained agent and run `protocol` with perfect readings on the task it was
    trained on; writes trials.csv, table1.csv, summary.json into `out_dir`."""
    from mowerlib.agent.checkpoint import Policy

    policy = Policy.load(agent_path)
    docking = policy.docking_config
    env_obs_size = MowerDockingVectorEnv(1, config=docking).single_observation_space.shape[0]
    policy.check_compatible(docking.action_array, env_obs_size)
    return evaluate_policy(
        policy.act,
        protocol,
        out_dir,
        seed=seed,
        docking_config=docking,
        runner=runner,
        extra={"agent": str(agent_path), "observation": "geometry (perfect readings)"},
    )
