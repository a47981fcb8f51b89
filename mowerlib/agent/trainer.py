"""The curriculum trainer as named steps: for each phase, `change_phase`, then `collect` one
vector step, `update` the learner, `validate` (final phase), until the phase's return
threshold or budget; `finish` keeps the best validated snapshot. See `mowerlib.agent.curriculum`
for what each setting does and why."""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mowerlib.agent.dqn import DoubleDQN, epsilon_at, lr_at
from mowerlib.agent.logs import EpisodeLog, MovingAverage, phase_end_message, write_episode_csv
from mowerlib.agent.network import observation_normalization
from mowerlib.agent.perturb import ReadingPerturbation
from mowerlib.agent.replay import ReplayBuffer, mirror_permutation
from mowerlib.agent.validation import GreedyValidation, patience_stop, select_snapshot
from mowerlib.core import DockingConfig, action_grid, newest_reading, observation_size
from mowerlib.core.reward import dock_v_tolerance
from mowerlib.geometry import Geometry

__all__ = [
    "CurriculumTrainer",
    "CurriculumResult",
    "PhaseRecord",
    "store_transitions",
]

if TYPE_CHECKING:
    from mowerlib.agent.curriculum_config import CurriculumConfig

log = logging.getLogger(__name__)


@dataclass
class PhaseRecord:
    """How one phase went."""

    phase: int
    threshold: float | None  # None: the phase ran its budget by design
    env_steps: int
    episodes: int
    updates: int
    wall_s: float
    moving_average: float  # at the end of the phase (NaN if no episode finished)
    reached_threshold: bool
    message: str
    stopped_by_patience: bool = False  # the final phase ended by `final_phase_patience`


@dataclass
class CurriculumResult:
    """The trained learner, per-phase records and the per-episode log (column → array)."""

    agent: DoubleDQN
    config: CurriculumConfig
    docking_config: DockingConfig
    phases: list[PhaseRecord]
    episodes: dict[str, np.ndarray]
    wall_s: float
    env_steps: int
    updates: int
    selected: dict | None = None  # the validation snapshot kept, if `select_best_policy`
    snapshots: list[tuple[dict, dict]] = field(default_factory=list)
    """every validated snapshot of the final phase: (validation figures, state dict)"""

    @property
    def env_steps_per_s(self) -> float:
        return self.env_steps / self.wall_s

    @property
    def updates_per_s(self) -> float:
        return self.updates / self.wall_s

    def summary(self) -> dict:
        """Plain-JSON figures of the run."""
        return {
            "wall_s": self.wall_s,
            "env_steps": self.env_steps,
            "updates": self.updates,
            "env_steps_per_s": self.env_steps_per_s,
            "updates_per_s": self.updates_per_s,
            "episodes": int(len(self.episodes["phase"])),
            "phases": [
                {
                    k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                    for k, v in vars(p).items()
                    if k != "stopped_by_patience" or v  # a phase without it, as before it
                }  # fmt: skip
                for p in self.phases
            ],
            "selected": self.selected,
        }


def store_transitions(
    buffer: ReplayBuffer,
    obs: np.ndarray,
    actions: np.ndarray,
    next_obs: np.ndarray,
    reward: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    info: dict,
    perturb: ReadingPerturbation | None = None,
) -> np.ndarray:
    """Add one vector step's transitions to `buffer`; returns the next observations as the
    agent sees them (perturbed or not), before the autoreset rows are replaced.

    With SAME_STEP autoreset, `next_obs` of a finished sub-env is already its next episode's
    first observation; the transition's s' is `info["final_obs"]`. Only `terminated` is
    stored as the no-bootstrap flag: a time-limit truncation bootstraps from s'.
    """
    done = terminated | truncated
    true_next = next_obs
    if done.any():
        true_next = next_obs.copy()
        true_next[done] = info["final_obs"][done]
    agent_next = perturb.step(true_next) if perturb is not None else true_next
    buffer.add(
        obs,
        actions,
        reward,
        agent_next,
        terminated,
        info["end_kind"],
        next_reading=newest_reading(true_next),
    )
    return agent_next


@dataclasses.dataclass
class _Phase:
    """The running state of one phase."""

    number: int
    threshold: float  # inf: the phase runs its budget
    budget: int
    window: MovingAverage
    started_s: float
    updates_before: int
    steps: int = 0
    episodes: int = 0
    reached: bool = False
    stopped_by_patience: bool = False
    moving_average: float = float("nan")


class CurriculumTrainer:
    """One curriculum run: the vector env, the learner, the replay buffer and the logs."""

    def __init__(
        self,
        config: CurriculumConfig,
        docking: DockingConfig,
        log_csv: str | os.PathLike | None = None,
        progress: bool = True,
        callback: Callable[[int, int, DoubleDQN], None] | None = None,
        callback_every: int = 100,
    ) -> None:
        from mowerlib.sim import MowerDockingVectorEnv

        cfg = self.config = config
        self.dqn = cfg.dqn
        if cfg.dock_y_tolerance_m is not None:  # the reward's bonus only near the line
            tolerance = dock_v_tolerance(Geometry(docking.geometry), cfg.dock_y_tolerance_m)
            reward = dataclasses.replace(docking.reward, dock_v_tolerance=tolerance)
            docking = dataclasses.replace(docking, reward=reward)
        if cfg.speeds_m_s is not None:  # the same steering rates at other speeds
            turn_rates = tuple(dict.fromkeys(float(w) for _, w in docking.actions))
            docking = dataclasses.replace(docking, actions=action_grid(cfg.speeds_m_s, turn_rates))
        self.task = docking  # what the result records; training may start from a wider box
        self.docking = dataclasses.replace(
            docking,
            start_x_m=cfg.start_x_m or docking.start_x_m,
            start_y_m=cfg.start_y_m or docking.start_y_m,
            start_theta_deg=cfg.start_theta_deg or docking.start_theta_deg,
        )
        self.n_phases = len(cfg.phase_thresholds)
        self.log_csv, self.progress = log_csv, progress
        self.callback, self.callback_every = callback, callback_every
        self.n = n = cfg.num_envs
        self.venv = MowerDockingVectorEnv(
            num_envs=n, max_episode_steps=cfg.max_episode_steps, curriculum_phase=1,
            config=self.docking, reality=cfg.train_reality, dynamics=cfg.train_dynamics,
            observation_commands=cfg.observation_commands, coast_at_line=cfg.coast_at_line,
        )  # fmt: skip
        geometry = Geometry(self.docking.geometry)
        self.target_v = geometry.target_v
        self.target_y = float(geometry.target_pose[1])
        obs_mean, obs_scale = observation_normalization(
            geometry, u_scale=cfg.observation_u_scale, v_scale=cfg.observation_v_scale,
            commands=cfg.observation_commands,
        )
        actions = self.docking.action_array
        self.agent = DoubleDQN(self.dqn, actions, obs_mean, obs_scale)
        obs_size = observation_size(cfg.observation_commands)
        self.buffer = ReplayBuffer(self.dqn.buffer_size, obs_size, seed=[self.dqn.seed, 2])
        self.mirror = mirror_permutation(actions, geometry) if cfg.mirror_augmentation else None
        image_size = (self.docking.geometry.image_width, self.docking.geometry.image_height)
        self.perturb = (
            ReadingPerturbation(cfg.perturbation, n, seed=[cfg.seed, 3], image_size=image_size)
            if cfg.perturb_readings
            else None
        )
        self.episodes = EpisodeLog()
        self.phases: list = []
        self.env_steps = 0
        self.random_rng = np.random.default_rng([cfg.seed, 4])
        self.validation = (
            GreedyValidation(
                self.docking,
                cfg.validation_starts,
                [cfg.seed, 5],
                cfg.max_episode_steps,
                task=self.task,
                reality=cfg.train_reality,
                dynamics=cfg.train_dynamics,
                observation_commands=cfg.observation_commands,
                coast_at_line=cfg.coast_at_line,
            )  # fmt: skip
            if cfg.select_best_policy
            else None
        )
        self.snapshots: list[tuple[dict, dict]] = []  # (validation figures, weights)
        self.obs: np.ndarray | None = None
        self.agent_obs: np.ndarray | None = None
        self.ep_return = np.zeros(n)

    @property
    def learning(self) -> bool:
        return len(self.buffer) >= self.dqn.learning_starts

    # ------------------------------------------------------------------ the run
    def run(self) -> CurriculumResult:
        """Every phase in order; returns a `CurriculumResult`."""
        from mowerlib.progress import progress

        t_start = time.perf_counter()
        self.bar = progress(total=int(sum(self.config.phase_max_env_steps)),
                            disable=not self.progress, unit="step", unit_scale=True,
                            desc="curriculum")  # fmt: skip
        self.obs, _ = self.venv.reset(seed=self.config.seed)
        for number in range(1, self.n_phases + 1):
            phase = self.change_phase(number)
            while phase.steps < phase.budget:
                self.collect(phase)
                self.update(phase)
                if self.validate(phase):
                    phase.stopped_by_patience = True
                    break
                if phase.window.full:
                    phase.moving_average = phase.window.mean
                    if phase.moving_average >= phase.threshold:
                        phase.reached = True
                        break
                self._show(phase)
            self.end_phase(phase)
        self.bar.close()
        return self.finish(time.perf_counter() - t_start)

    def change_phase(self, number: int) -> _Phase:
        """Start phase `number`: its reward on the env and, relabelled, on the stored
        transitions; every sub-env restarted so no episode mixes two rewards."""
        cfg = self.config
        if number > 1:
            self.venv.curriculum_phase = number
            reward = self.docking.reward
            self.buffer.relabel(reward.phase(number), self.target_v, reward)
            self.obs, _ = self.venv.reset()
        self.agent_obs = self.perturb.reset(self.obs) if self.perturb is not None else self.obs
        self.ep_return = np.zeros(self.n)
        threshold = cfg.phase_thresholds[number - 1]
        return _Phase(number, float("inf") if threshold is None else float(threshold),
                      int(cfg.phase_max_env_steps[number - 1]), MovingAverage(cfg.return_window),
                      time.perf_counter(), self.agent.n_updates)  # fmt: skip

    def collect(self, phase: _Phase) -> None:
        """One vector step with the ε-greedy policy (uniform before learning starts), its
        transitions stored and finished episodes logged."""
        n = self.n
        if not self.learning:
            actions = self.random_rng.integers(0, self.agent.n_actions, size=n)
        else:
            actions = self.agent.act(self.agent_obs, epsilon_at(self.env_steps, self.dqn))
        next_obs, reward, terminated, truncated, info = self.venv.step(actions)
        done = terminated | truncated
        agent_next = store_transitions(self.buffer, self.agent_obs, actions, next_obs, reward,
                                       terminated, truncated, info, self.perturb)  # fmt: skip
        self.ep_return += reward
        self.env_steps += n
        phase.steps += n
        if done.any():
            finished = self.ep_return[done]
            self.episodes.add_finished(info, done, finished, phase.number, self.env_steps,
                                       self.target_y)  # fmt: skip
            phase.window.add(finished)
            phase.episodes += len(finished)
            self.ep_return[done] = 0.0
            if self.perturb is not None:
                agent_next = self.perturb.reset(next_obs, done)
        self.obs = next_obs
        self.agent_obs = agent_next if self.perturb is not None else next_obs

    def update(self, phase: _Phase) -> None:
        """The learning-rate schedule, then `updates_per_step` Double DQN updates."""
        dqn = self.dqn
        if phase.number == self.n_phases and dqn.final_learning_rate != dqn.learning_rate:
            self.agent.set_learning_rate(lr_at(phase.steps / phase.budget, True, dqn))
        if self.learning:
            for _ in range(dqn.updates_per_step):
                self.agent.update(self.buffer.sample(dqn.batch_size, self.mirror))
        if self.callback is not None and (phase.steps // self.n) % self.callback_every == 0:
            self.callback(phase.number, self.env_steps, self.agent)

    def validate(self, phase: _Phase) -> bool:
        """In the final phase, every `validation_every` vector steps: the greedy policy on
        the fixed validation starts, kept with its weights as a snapshot. True when the
        phase is to end here by `final_phase_patience`."""
        if (
            self.validation is None
            or phase.number != self.n_phases
            or not self.learning
            or (phase.steps // self.n) % self.config.validation_every != 0
        ):
            return False
        figures = self.validation.run(self.agent, phase.number)
        figures.update(phase=phase.number, env_steps=self.env_steps, updates=self.agent.n_updates)
        state = {k: v.clone() for k, v in self.agent.online.state_dict().items()}
        self.snapshots.append((figures, state))  # ~10 kB each
        patience = self.config.final_phase_patience
        if patience is None:
            return False
        return patience_stop([f for f, _ in self.snapshots], patience) == len(self.snapshots)

    def end_phase(self, phase: _Phase) -> None:
        """Record how the phase ended; write the episode log."""
        cfg = self.config
        if phase.window.count and not phase.window.full:
            phase.moving_average = phase.window.mean
        patience = cfg.final_phase_patience if phase.stopped_by_patience else None
        message = phase_end_message(phase.number, phase.threshold, phase.reached, phase.budget,
                                    phase.steps, phase.moving_average,
                                    cfg.return_window, patience)  # fmt: skip
        log.info(message)
        if self.progress:
            self.bar.write(message)
        self.phases.append(PhaseRecord(
            phase=phase.number, threshold=cfg.phase_thresholds[phase.number - 1],
            env_steps=phase.steps, episodes=phase.episodes,
            updates=self.agent.n_updates - phase.updates_before,
            wall_s=time.perf_counter() - phase.started_s, moving_average=phase.moving_average,
            reached_threshold=phase.reached, message=message,
            stopped_by_patience=phase.stopped_by_patience,
        ))  # fmt: skip
        if self.log_csv is not None:
            write_episode_csv(Path(self.log_csv), self.episodes.columns())

    def finish(self, wall_s: float) -> CurriculumResult:
        """Keep the best validated snapshot (if any); the `CurriculumResult`."""
        best = None
        if self.snapshots:
            best, best_state = self.snapshots[select_snapshot([f for f, _ in self.snapshots])]
            self.agent.online.load_state_dict(best_state)
            message = (
                f"kept the greedy snapshot after {best['env_steps']:,} env steps: on "
                f"{self.config.validation_starts} random starts {best['success_rate']:.1%} "
                f"docked; in the task's box {best['precise_rate']:.1%} within 2 cm and 3°, "
                f"mean offsets {best['mae_x_cm']:.2f} cm, {best['mae_theta_deg']:.2f}°"
            )
            log.info(message)
            if self.progress:
                print(message)
        return CurriculumResult(
            agent=self.agent, config=self.config, docking_config=self.task, phases=self.phases,
            episodes=self.episodes.columns(), wall_s=wall_s, env_steps=self.env_steps,
            updates=self.agent.n_updates, selected=best, snapshots=self.snapshots,
        )  # fmt: skip

    def _show(self, phase: _Phase) -> None:
        if self.progress and (phase.steps // self.n) % 100 == 0 and phase.window.count:
            self.bar.set_postfix(phase=phase.number, avg=f"{phase.window.mean:.0f}", refresh=False)
        self.bar.update(self.n)
