"""The Double DQN docking agent: Q network, replay buffer, learner, curriculum, checkpoints.

Entry points: `train(out_path, config)` runs the four-phase curriculum and saves the agent;
`Policy.load(path)` gives the trained policy (`act`, `command`, `export_onnx`).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

from mowerlib.agent.checkpoint import CheckpointError, Policy
from mowerlib.agent.curriculum import (
    CurriculumConfig,
    CurriculumResult,
    plot_training_curves,
    read_episode_log,
    train_curriculum,
)
from mowerlib.agent.dqn import DoubleDQN, DQNConfig, double_dqn_target, soft_update
from mowerlib.agent.network import QNetwork
from mowerlib.agent.perturb import PerturbationConfig
from mowerlib.agent.replay import ReplayBuffer
from mowerlib.sim import DockingConfig

__all__ = [
    "CheckpointError",
    "CurriculumConfig",
    "CurriculumResult",
    "DQNConfig",
    "DoubleDQN",
    "PerturbationConfig",
    "Policy",
    "QNetwork",
    "ReplayBuffer",
    "TrainResult",
    "double_dqn_target",
    "plot_training_curves",
    "read_episode_log",
    "soft_update",
    "train",
    "train_curriculum",
]


_TIMING = ("wall_s", "env_steps_per_s", "updates_per_s")


def _without_timing(summary: dict) -> dict:
    """The run's figures without its wall clock, for the checkpoint: the same seed gives the
    same bytes (the timings are in `TrainResult.summary()` and the log)."""
    out = {k: v for k, v in summary.items() if k not in _TIMING}
    out["phases"] = [{k: v for k, v in p.items() if k not in _TIMING}
                     for p in summary.get("phases", [])]  # fmt: skip
    return out


@dataclass
class TrainResult:
    """What `train` wrote, and the run's figures."""

    checkpoint: Path
    episode_log: Path
    figure: Path | None
    curriculum: CurriculumResult

    def summary(self) -> dict:
        return {
            "checkpoint": str(self.checkpoint),
            "episode_log": str(self.episode_log),
            "figure": str(self.figure) if self.figure else None,
            **self.curriculum.summary(),
        }


def train(
    out_path: str | os.PathLike,
    config: CurriculumConfig | None = None,
    docking_config: DockingConfig | None = None,
    episode_log: str | os.PathLike | None = None,
    figure: str | os.PathLike | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train through the curriculum and save the agent to `out_path` (a checkpoint).

    Also writes the per-episode CSV (default `<out>.episodes.csv`) and Fig. 4 (default
    `<out>.training.png`; pass `figure=False`-y "" to skip).
    """
    out = Path(out_path)
    cfg = config if config is not None else CurriculumConfig()
    log_path = Path(episode_log) if episode_log else out.with_name(out.name + ".episodes.csv")
    if figure is None:
        fig_path: Path | None = out.with_name(out.name + ".training.png")
    else:
        fig_path = Path(figure) if figure else None
    result = train_curriculum(cfg, docking_config, log_csv=log_path, progress=progress)
    training_config = dataclasses.asdict(cfg)
    options = ("train_dynamics", "final_phase_patience", "dock_y_tolerance_m", "speeds_m_s")
    for option in options:
        if training_config[option] is None:  # a record without the option stays as before it
            del training_config[option]
    if not training_config["coast_at_line"]:
        del training_config["coast_at_line"]
    policy = Policy(
        result.agent.online,
        result.docking_config,
        training_config=training_config,
        training_summary=_without_timing(result.summary()),
    )
    policy.save(out)
    if fig_path is not None:
        plot_training_curves(
            result.episodes, fig_path, window=cfg.return_window, thresholds=cfg.phase_thresholds
        )
    return TrainResult(out, log_path, fig_path, result)
