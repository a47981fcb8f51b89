"""Greedy validation on fixed random starts: how the best snapshot of the final phase is picked."""

from __future__ import annotations

import numpy as np

from mowerlib.agent.dqn import DoubleDQN
from mowerlib.core import SUCCESS_THETA_DEG, SUCCESS_X_M
from mowerlib.core.dynamics import DynamicsRanges
from mowerlib.reality import RealityConfig
from mowerlib.sim import DockingConfig, EndKind, MowerDockingVectorEnv

__all__ = [
    "GreedyValidation",
    "select_snapshot",
    "patience_stop",
    "PRECISE_X_CM",
    "PRECISE_THETA_DEG",
]

PRECISE_X_CM = 2.0  # the accuracy aims for the largest offsets: |X| ≤ 2 cm ...
PRECISE_THETA_DEG = 3.0  # ... and |θ| ≤ 3°
SUCCESS_TOLERANCE = 0.005  # docking rates this close to the best count as equal (5 in 1024)
PRECISE_TOLERANCE = 0.01  # the same for the rate within 2 cm and 3°


class GreedyValidation:
    """Greedy episodes from fixed random starts, for picking the best snapshot of a phase.

    The starts are drawn once (seeded) from the training start distribution (`docking`'s),
    which by default is wider than the task's (`task`'s, the paper's box): the docking rate
    counts every start, edges included, while the precision figures count the starts inside
    the task's box. Not the paper90 grid, which stays a held-out test. Readings are perfect.
    With a `reality` (the training option), the env runs it, with the same draws in every
    validation run, so snapshots are compared on one set of gain errors and noise; with
    `dynamics` (`CurriculumConfig.train_dynamics`) likewise, one draw per start.
    """

    def __init__(
        self,
        docking: DockingConfig,
        n_starts: int,
        seed,
        max_episode_steps: int,
        task: DockingConfig | None = None,
        reality: RealityConfig | None = None,
        dynamics: DynamicsRanges | None = None,
        observation_commands: int = 0,
        coast_at_line: bool = False,
    ) -> None:
        rng = np.random.default_rng(seed)
        low, high = docking.start_low_high()
        poses = rng.uniform(low, high, size=(n_starts, 3))  # (N, 3) m, m, rad
        task_low, task_high = (task or docking).start_low_high()
        self.in_task = np.all((poses >= task_low) & (poses <= task_high), axis=1)  # (N,)
        poses[:, 2] = np.degrees(poses[:, 2])  # the env's pose option takes degrees
        self.poses = poses
        self.max_episode_steps = max_episode_steps
        self.venv = MowerDockingVectorEnv(n_starts, max_episode_steps, config=docking,
                                          reality=reality, dynamics=dynamics,
                                          observation_commands=observation_commands,
                                          coast_at_line=coast_at_line)  # fmt: skip
        # the actuation's and the dynamics' draws, the same in every run (common random
        # numbers)
        drawn = reality is not None or dynamics is not None
        self.reality_seed = int(rng.integers(2**31)) if drawn else None
        self.target_y = float(self.venv.geometry.target_pose[1])
        self._workspace: dict = {}

    def run(self, agent: DoubleDQN, phase: int) -> dict:
        """The greedy policy's figures: `return` (mean, under `phase`'s reward) and
        `success_rate` (docked with |X| < 4 cm, |θ| < 7°) over every start; over the starts
        inside the task's box, `precise_rate` (docked with |X| < 2 cm, |θ| < 3°; over every
        start: `precise_rate_all`), `mae_x_cm`
        and `mae_theta_deg`; and `offsets`, their mean in units of the accuracy aims
        (0.5 cm, 1°). These, not the return, pick the snapshot (`select_snapshot`): the
        paper's stated goal is to minimize the X and θ offsets at the stop, and inside the
        reward's bonus zone (|u1|, |u2| < c1, which admits e.g. 1.8 cm with 3.3° together)
        the return no longer tells."""
        venv = self.venv
        obs, _ = venv.reset(seed=self.reality_seed, options={"pose": self.poses, "phase": phase})
        n = len(self.poses)
        total = np.zeros(n)
        final = np.zeros((n, 3))
        docked = np.zeros(n, dtype=bool)
        running = np.ones(n, dtype=bool)
        for _ in range(self.max_episode_steps):
            obs, reward, terminated, truncated, info = venv.step(
                agent.act(obs, 0.0, self._workspace)
            )
            total += np.where(running, reward, 0.0)
            done = (terminated | truncated) & running
            if done.any():
                final[done] = info["final_pose"][done]
                docked |= done & (info["end_kind"] == EndKind.DOCKED)
                running &= ~done
                if not running.any():
                    break
        x_cm, theta_deg = 100.0 * np.abs(final[:, 0]), np.abs(np.degrees(final[:, 2]))
        success = docked & (x_cm < 100 * SUCCESS_X_M) & (theta_deg < SUCCESS_THETA_DEG)
        precise = success & (x_cm < PRECISE_X_CM) & (theta_deg < PRECISE_THETA_DEG)
        inside = self.in_task
        figures = {
            "return": float(total.mean()),
            "success_rate": float(success.mean()),
            "precise_rate": float(precise[inside].mean()),
            "precise_rate_all": float(precise.mean()),
            "mae_x_cm": float(x_cm[inside].mean()),
            "mae_theta_deg": float(theta_deg[inside].mean()),
        }
        figures["offsets"] = 0.5 * (figures["mae_x_cm"] / 0.5 + figures["mae_theta_deg"] / 1.0)
        return figures


def select_snapshot(figures: list[dict]) -> int:
    """The index of the best of several validated snapshots.

    Among the snapshots that dock nearly as many starts as the best one (within
    `SUCCESS_TOLERANCE`), keep those nearly as often within 2 cm and 3° over every start as
    the best of them (within `PRECISE_TOLERANCE`; the wider training box's hard starts —
    close to the station, offset and heading away — are where imprecise policies show), and
    pick the smallest mean offsets in the task's box (in units of the aims, 0.5 cm and 1°).
    Tolerances rather than a strict order: one start more or less is noise, and should not
    outweigh a policy that is precise everywhere. It stays against the last weights by the
    agent rule (results/tuning/agent_defaults.json; the history: benchmarks/tuning/RECORDS.md).
    """
    if not figures:
        raise ValueError("no snapshots to select from")
    success = np.array([f["success_rate"] for f in figures])
    precise = np.array([f["precise_rate_all"] for f in figures])
    offsets = np.array([f["offsets"] for f in figures])
    ok = success >= success.max() - SUCCESS_TOLERANCE
    ok &= precise >= precise[ok].max() - PRECISE_TOLERANCE
    candidates = np.flatnonzero(ok)
    return int(candidates[np.argmin(offsets[candidates])])


def patience_stop(figures: list[dict], patience: int) -> int | None:
    """How many validations the final phase runs under the patience rule: the first n at
    which the snapshot `select_snapshot` keeps among the first n has not changed over the
    last `patience` validations (the same one kept after each of validations n − patience
    … n; one kept before, replaced and kept again counts from its return); None when that
    never happens within `figures` (the phase runs its budget).

    Stopping there changes no weights: the snapshots before the stop are the same, the
    learning-rate decay runs on the phase's budget either way, and the snapshot kept is the
    one kept after n validations. It differs from the whole budget's only if a later
    snapshot would have won (`benchmarks/tuning/final_phase_stop.py` counts how often)."""
    if patience < 1:
        raise ValueError(f"patience must be a number of validations ≥ 1, got {patience!r}")
    kept, since = None, 0
    for n in range(1, len(figures) + 1):
        now = select_snapshot(figures[:n])
        since = since + 1 if now == kept else 0
        kept = now
        if since >= patience:
            return n
    return None
