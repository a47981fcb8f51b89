"""Training logs: the per-episode CSV, the moving average that ends a phase, what the log says
when a phase ends, and Fig. 4."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from mowerlib.core import SUCCESS_THETA_DEG, SUCCESS_X_M, EndKind

__all__ = [
    "EPISODE_LOG_COLUMNS",
    "EpisodeLog",
    "MovingAverage",
    "phase_end_message",
    "SUCCESS_THETA_DEG",
    "SUCCESS_X_M",
    "plot_training_curves",
    "read_episode_log",
    "write_episode_csv",
]


EPISODE_LOG_COLUMNS = (
    "phase",
    "global_step",
    "episode_return",
    "episode_length",
    "end_kind",
    "success",
    "x_error_cm",
    "y_error_cm",
    "theta_error_deg",
)


def phase_end_message(
    phase: int,
    threshold: float,
    reached: bool,
    budget: int,
    steps: int,
    moving_average: float,
    window: int,
    patience: int | None = None,
) -> str:
    """What the log says when a phase ends: the threshold was reached, the kept snapshot
    stayed the same for `patience` validations, or the budget ran out (plainly, when there
    was a threshold to reach)."""
    if patience is not None:
        return (
            f"phase {phase} ended after {steps:,} of its {budget:,} env steps: the kept "
            f"snapshot has not changed over {patience} validations; moving average return "
            f"{moving_average:.1f}"
        )
    if threshold == float("inf"):
        return (
            f"phase {phase} ended: its budget of {budget:,} env steps (no return threshold); "
            f"moving average return {moving_average:.1f}"
        )
    if reached:
        return (
            f"phase {phase} ended: moving average return {moving_average:.1f} over {window} "
            f"episodes reached the threshold {threshold:.1f} after {steps:,} env steps"
        )
    return (
        f"phase {phase} ended: step budget of {budget:,} env steps exhausted; moving average "
        f"return {moving_average:.1f} is BELOW the threshold {threshold:.1f}"
    )


class EpisodeLog:
    """Collects finished episodes as arrays (cheap per step), exposes them by column."""

    def __init__(self) -> None:
        self._chunks: list[dict[str, np.ndarray]] = []

    def add(self, **columns: np.ndarray) -> None:
        self._chunks.append(columns)

    def add_finished(
        self,
        info: dict,
        done: np.ndarray,
        returns: np.ndarray,
        phase: int,
        env_steps: int,
        target_y: float,
    ) -> None:
        """Log the episodes that ended in this vector step (rows `done`)."""
        pose = info["final_pose"][done]  # (M, 3)
        ends = info["end_kind"][done]
        x_err, theta_err = pose[:, 0], np.degrees(pose[:, 2])
        success = (
            (ends == EndKind.DOCKED)
            & (np.abs(x_err) < SUCCESS_X_M)
            & (np.abs(theta_err) < SUCCESS_THETA_DEG)
        )
        self.add(
            phase=np.full(len(returns), phase),
            global_step=np.full(len(returns), env_steps),
            episode_return=returns.copy(),
            episode_length=info["episode_steps"][done],
            end_kind=ends,
            success=success.astype(int),
            x_error_cm=100.0 * x_err,
            y_error_cm=100.0 * (pose[:, 1] - target_y),
            theta_error_deg=theta_err,
        )

    def columns(self) -> dict[str, np.ndarray]:
        if not self._chunks:
            return {name: np.zeros(0) for name in EPISODE_LOG_COLUMNS}
        return {
            name: np.concatenate([c[name] for c in self._chunks]) for name in EPISODE_LOG_COLUMNS
        }


def write_episode_csv(path: Path, episodes: dict[str, np.ndarray]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    n = len(episodes["phase"])
    with open(tmp, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(EPISODE_LOG_COLUMNS)
        for i in range(n):
            writer.writerow(
                [
                    int(episodes["phase"][i]),
                    int(episodes["global_step"][i]),
                    f"{episodes['episode_return'][i]:.4f}",
                    int(episodes["episode_length"][i]),
                    int(episodes["end_kind"][i]),
                    int(episodes["success"][i]),
                    f"{episodes['x_error_cm'][i]:.4f}",
                    f"{episodes['y_error_cm'][i]:.4f}",
                    f"{episodes['theta_error_deg'][i]:.4f}",
                ]
            )
    os.replace(tmp, path)
    return path


def read_episode_log(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The per-episode CSV back as column → array."""
    data = np.genfromtxt(path, delimiter=",", names=True, dtype=float, ndmin=1)
    return {name: np.asarray(data[name]) for name in EPISODE_LOG_COLUMNS}


class MovingAverage:
    """Mean of the last `window` values added (fewer until full), O(1) per value read."""

    def __init__(self, window: int) -> None:
        self.values = np.zeros(window)
        self.count = 0  # values added so far
        self._sum = 0.0

    @property
    def full(self) -> bool:
        return self.count >= len(self.values)

    @property
    def mean(self) -> float:
        return self._sum / min(self.count, len(self.values)) if self.count else float("nan")

    def add(self, values: np.ndarray) -> None:
        w = len(self.values)
        for v in np.asarray(values, dtype=float).ravel():
            slot = self.count % w
            self._sum += v - self.values[slot]
            self.values[slot] = v
            self.count += 1
            if slot == w - 1:  # once per wrap: recompute, against rounding drift
                self._sum = float(self.values.sum())


MAX_POINTS_SHOWN = 20_000
"""episodes drawn as dots per panel of Fig. 4 (the moving average uses every episode)"""


def plot_training_curves(
    episodes: dict[str, np.ndarray] | str | os.PathLike,
    path: str | os.PathLike | None = None,
    window: int = 1000,
    thresholds: tuple[float, ...] | None = None,
):
    """Fig. 4: one panel per phase, episode return and its moving average. Returns the
    `Figure`, written to `path` (PNG) if given."""
    from matplotlib.ticker import FuncFormatter

    from mowerlib.report import new_figure, save_figure

    if not isinstance(episodes, dict):
        episodes = read_episode_log(episodes)
    phase = np.asarray(episodes["phase"]).astype(int)
    returns = np.asarray(episodes["episode_return"], dtype=float)
    fig = new_figure((10, 7), layout="constrained")
    axes = fig.subplots(2, 2)
    for k, ax in enumerate(axes.flat, start=1):
        r = returns[phase == k]
        ax.set_title(f"phase {k} (reward $r^{k}$)")
        ax.set_xlabel("episode in phase (thousands)")
        ax.set_ylabel("episode return")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}"))  # no overlap
        if len(r) == 0:
            ax.text(0.5, 0.5, "not reached", ha="center", va="center", transform=ax.transAxes)
            continue
        idx = np.arange(len(r))
        shown = idx[:: max(1, len(r) // MAX_POINTS_SHOWN)]  # evenly thinned: a smaller PNG
        ax.plot(shown, r[shown], ".", ms=1, alpha=0.25, color="tab:blue", label="episode")
        w = max(1, min(window, len(r)))
        avg = np.convolve(r, np.ones(w) / w, mode="valid")
        ax.plot(idx[w - 1 :], avg, color="tab:red", lw=1.5, label=f"moving average ({w})")
        if thresholds is not None and k <= len(thresholds) and thresholds[k - 1] is not None:
            ax.axhline(thresholds[k - 1], color="k", ls="--", lw=1, label="threshold")
        lo, hi = np.percentile(r, [1, 100])
        ax.set_ylim(lo - 0.05 * (hi - lo + 1), hi + 0.05 * (hi - lo + 1))
        ax.legend(loc="lower right", fontsize=8)
    return save_figure(fig, path, dpi=120)
