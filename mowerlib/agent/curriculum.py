"""The four-phase curriculum trainer (Section III-B of the paper) and Fig. 4.

Phases 1–4 run in order on the numpy vector env. A phase ends when the moving average of
the last `return_window` episode returns (episodes of that phase only) reaches the phase's
threshold, or when its env-step budget runs out; the log says which. On a phase change the
replay buffer is relabelled with the new phase's reward instead of being thrown away, and the
sub-envs are reset so that no episode mixes two rewards.

What the defaults add to the paper's recipe, each for a measured reason (the config fields
say more; figures in `results/benchmarks/agent_training.json`):

- training starts from a wider box than the paper's (±0.3 m, ±0.3 m, ±40°), so the
  paper90 grid's corners lie inside the training distribution;
- every sampled transition is replaced by its left–right mirror image with probability 1/2
  (the task is symmetric), which removes a left/right bias the agent otherwise picks up;
- the network sees the lateral readings u magnified (scale 0.05): the last centimetre is a
  change of 0.02 in u1;
- the final phase trains to its budget and the best greedy snapshot on fixed random
  validation starts (the task's box, not the paper90 grid) is kept: the greedy policy of a
  DQN with this small network jitters from update to update (docking rates on the grid of
  0.6–1.0 within a few thousand updates), and the reward is flat inside the bonus zone,
  so neither the last weights nor the return pick a precise policy.

How the default thresholds were chosen: see `CurriculumConfig.phase_thresholds`.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from mowerlib.agent.dqn import DoubleDQN, DQNConfig, epsilon_at
from mowerlib.agent.logs import (
    EPISODE_LOG_COLUMNS,
    EpisodeLog,
    MovingAverage,
    plot_training_curves,
    read_episode_log,
    write_episode_csv,
)
from mowerlib.agent.network import observation_normalization
from mowerlib.agent.perturb import PerturbationConfig, ReadingPerturbation
from mowerlib.agent.replay import ReplayBuffer, mirror_permutation
from mowerlib.agent.validation import GreedyValidation, select_snapshot
from mowerlib.geometry import Geometry
from mowerlib.sim import DockingConfig, MowerDockingVectorEnv

__all__ = [
    "CurriculumConfig",
    "PhaseRecord",
    "CurriculumResult",
    "train_curriculum",
    "plot_training_curves",
    "read_episode_log",
    "store_transitions",
    "MovingAverage",
    "GreedyValidation",
    "EPISODE_LOG_COLUMNS",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CurriculumConfig:
    """The curriculum trainer's settings; `dqn` holds the learner's."""

    num_envs: int = 256
    """sub-envs of the vector env stepped in lockstep"""
    max_episode_steps: int = 300
    """time limit (a truncation, bootstrapped)"""
    start_x_m: tuple[float, float] | None = (-0.3, 0.3)
    """training start X ~ U(low, high); None: the docking config's (the paper's ±0.2 m)"""
    start_y_m: tuple[float, float] | None = (-0.3, 0.3)
    """training start Y ~ U(low, high); None: the docking config's"""
    start_theta_deg: tuple[float, float] | None = (-40.0, 40.0)
    """training start θ ~ U(low, high); None: the docking config's (±30°). Wider than the
    paper's box so that the paper90 grid's corners (e.g. X = 0.2 m, Y = 0.2 m, θ = −30°:
    close, offset and heading away, which needs a slow, sharp turn) lie inside the training
    distribution rather than on its edge, where few episodes start"""
    phase_thresholds: tuple[float | None, ...] = (-260.0, -130.0, -150.0, None)
    """moving-average episode return (over `return_window` episodes of the phase, ε-greedy,
    training starts) that ends each phase; None: the phase runs its whole budget. Chosen
    from five seeds trained with every phase at a fixed budget: phase 1's average levels off
    at −240 … −250 (a fast approach that docks), which −260 catches after ~1.5M steps;
    phase 2 starts at −270 … −150 (the relabelled phase-1 policy already earns some bonuses)
    and peaks at −105 … −130, so −130 marks a policy that has learned the phase (0.3–0.7M
    steps; one seed in five runs to the budget); phase 3 starts at −330 … −150 and peaks at
    −150 … −125, passing −150 after 0–2M steps. In phase 4 the return stopped tracking
    precision (its average at the best snapshots ranged from −210 to −130: inside the bonus
    zone the reward is flat), so the final phase trains to its budget and
    `select_best_policy` keeps its best snapshot."""
    phase_max_env_steps: tuple[int, ...] = (2_500_000, 2_500_000, 2_500_000, 6_000_000)
    """env steps (summed over sub-envs) after which a phase ends even below its threshold;
    the final phase's budget is where the precision comes from (the best snapshots came
    2–5M steps into it)"""
    return_window: int = 1000
    """episodes in the moving average"""
    perturb_readings: bool = False
    """train on perturbed readings (Gaussian noise, dropped detections); see `perturbation`.
    Off by default: measured on one seed at the field detector's levels, it did not help —
    paper90 with 0.4 px noise and 1 % drops 0.88 docked vs 0.99 trained clean, and with the
    field detector in the loop 90/90 for both but MAE 1.1 cm, 1.5° vs 0.23 cm, 0.48°"""
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    """the perturbation's levels when `perturb_readings`"""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """the Double DQN learner"""
    observation_u_scale: float | None = 0.05
    """the network's input scale for the u (lateral) readings; None: their spread over the
    task envelope (~0.2, see `observation_normalization`). 0.05 magnifies the readings that
    decide the last centimetre (1 cm of X moves u1 by 0.02): with it, the seeds that had
    stalled at ~1 cm errors reached millimetres, while 0.02 (and a v scale of 0.1) made
    training less stable"""
    observation_v_scale: float | None = None
    """the same for the v (distance) readings"""
    mirror_augmentation: bool = True
    """replace each sampled transition by its left–right mirror image with probability 1/2
    (the task is symmetric; see `mirror_permutation`): twice the data, and no left/right bias"""
    select_best_policy: bool = True
    """keep the final phase's best greedy snapshot as the result, rather than the weights of
    its last update: the greedy policy of a DQN jitters from one update to the next, and
    this picks a good moment, as the paper's return threshold does (see `select_snapshot`
    for what "best" means)"""
    validation_starts: int = 1024
    """random start poses (fixed, seeded, from the training distribution; about a third fall
    in the task's box) of the validation"""
    validation_every: int = 250
    """vector steps between two validations in the final phase"""
    seed: int = 0
    """seeds the env; the learner is seeded by `dqn.seed`"""

    def __post_init__(self) -> None:
        if len(self.phase_thresholds) != len(self.phase_max_env_steps):
            raise ValueError(
                f"phase_thresholds ({len(self.phase_thresholds)}) and phase_max_env_steps "
                f"({len(self.phase_max_env_steps)}) must give one value per phase"
            )
        if self.num_envs < 1 or self.return_window < 1:
            raise ValueError(
                f"num_envs and return_window must be ≥ 1, got {self.num_envs}, {self.return_window}"
            )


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
                }  # fmt: skip
                for p in self.phases
            ],
            "selected": self.selected,
        }


def _phase_end_message(
    phase: int,
    threshold: float,
    reached: bool,
    budget: int,
    steps: int,
    moving_average: float,
    window: int,
) -> str:
    """What the log says when a phase ends: the threshold was reached, or the budget ran
    out (plainly, when there was a threshold to reach)."""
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
        next_reading=true_next[:, -4:],
    )
    return agent_next


def train_curriculum(
    config: CurriculumConfig | None = None,
    docking_config: DockingConfig | None = None,
    log_csv: str | os.PathLike | None = None,
    progress: bool = True,
    callback: Callable[[int, int, DoubleDQN], None] | None = None,
    callback_every: int = 100,
) -> CurriculumResult:
    """Train a Double DQN agent through the curriculum phases; returns the learner and logs.

    `log_csv`: where the per-episode CSV goes (written at the end of each phase).
    `callback(phase, env_steps, agent)`: called every `callback_every` vector steps (e.g. to
    evaluate the greedy policy while training).
    """
    cfg = config if config is not None else CurriculumConfig()
    docking = docking_config if docking_config is not None else DockingConfig()
    dqn_cfg = cfg.dqn
    n_phases = len(cfg.phase_thresholds)
    if n_phases > len(docking.reward.phases):
        raise ValueError(
            f"the curriculum has {n_phases} phases but the reward config defines only "
            f"{len(docking.reward.phases)}"
        )
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny networks: threads cost more than they give
    try:
        return _train(cfg, docking, dqn_cfg, n_phases, log_csv, progress, callback, callback_every)
    finally:
        torch.set_num_threads(old_threads)


def _train(
    cfg, docking, dqn_cfg, n_phases, log_csv, progress, callback, callback_every
) -> CurriculumResult:
    from tqdm.auto import tqdm

    n = cfg.num_envs
    task = docking  # what the result records; training may start from a wider box
    docking = dataclasses.replace(
        docking,
        start_x_m=cfg.start_x_m or docking.start_x_m,
        start_y_m=cfg.start_y_m or docking.start_y_m,
        start_theta_deg=cfg.start_theta_deg or docking.start_theta_deg,
    )
    venv = MowerDockingVectorEnv(
        num_envs=n, max_episode_steps=cfg.max_episode_steps, curriculum_phase=1, config=docking
    )
    geometry = Geometry(docking.geometry)
    target_v = (float(geometry.target_readings[1]), float(geometry.target_readings[3]))
    target_y = float(geometry.target_pose[1])
    obs_mean, obs_scale = observation_normalization(
        geometry, u_scale=cfg.observation_u_scale, v_scale=cfg.observation_v_scale
    )
    agent = DoubleDQN(dqn_cfg, docking.action_array, obs_mean, obs_scale)
    obs_size = venv.single_observation_space.shape[0]
    buffer = ReplayBuffer(dqn_cfg.buffer_size, obs_size, seed=[dqn_cfg.seed, 2])
    mirror = mirror_permutation(docking.action_array, geometry) if cfg.mirror_augmentation else None
    perturb = (
        ReadingPerturbation(
            cfg.perturbation,
            n,
            seed=[cfg.seed, 3],
            image_size=(docking.geometry.image_width, docking.geometry.image_height),
        )
        if cfg.perturb_readings
        else None
    )
    episodes = EpisodeLog()
    phases: list[PhaseRecord] = []
    env_steps = 0
    t_start = time.perf_counter()
    bar = tqdm(
        total=int(sum(cfg.phase_max_env_steps)),
        disable=not progress,
        unit="step",
        unit_scale=True,
        desc="curriculum",
    )
    random_rng = np.random.default_rng([cfg.seed, 4])
    validation = (
        GreedyValidation(
            docking, cfg.validation_starts, [cfg.seed, 5], cfg.max_episode_steps, task=task
        )
        if cfg.select_best_policy
        else None
    )
    snapshots: list[tuple[dict, dict]] = []  # (validation figures, weights) of the last phase
    obs, _ = venv.reset(seed=cfg.seed)
    for phase in range(1, n_phases + 1):
        t_phase = time.perf_counter()
        updates_before = agent.n_updates
        if phase > 1:
            venv.curriculum_phase = phase
            buffer.relabel(docking.reward.phase(phase), target_v, docking.reward)
            obs, _ = venv.reset()
        agent_obs = perturb.reset(obs) if perturb is not None else obs
        threshold = cfg.phase_thresholds[phase - 1]
        threshold = float("inf") if threshold is None else float(threshold)
        budget = int(cfg.phase_max_env_steps[phase - 1])
        window = MovingAverage(cfg.return_window)
        ep_return = np.zeros(n)
        phase_steps = 0
        phase_episodes = 0
        reached = False
        moving_average = float("nan")
        while phase_steps < budget:
            if len(buffer) < dqn_cfg.learning_starts:
                actions = random_rng.integers(0, agent.n_actions, size=n)
            else:
                actions = agent.act(agent_obs, epsilon_at(env_steps, dqn_cfg))
            next_obs, reward, terminated, truncated, info = venv.step(actions)
            done = terminated | truncated
            agent_next = store_transitions(
                buffer, agent_obs, actions, next_obs, reward, terminated, truncated, info, perturb
            )
            ep_return += reward
            env_steps += n
            phase_steps += n
            if done.any():
                finished = ep_return[done]
                episodes.add_finished(info, done, finished, phase, env_steps, target_y)
                window.add(finished)
                phase_episodes += len(finished)
                ep_return[done] = 0.0
                if perturb is not None:
                    agent_next = perturb.reset(next_obs, done)
            agent_obs = agent_next if perturb is not None else next_obs
            if phase == n_phases and dqn_cfg.final_learning_rate != dqn_cfg.learning_rate:
                frac = min(1.0, phase_steps / budget)
                agent.set_learning_rate(
                    dqn_cfg.learning_rate
                    + frac * (dqn_cfg.final_learning_rate - dqn_cfg.learning_rate)
                )
            if len(buffer) >= dqn_cfg.learning_starts:
                for _ in range(dqn_cfg.updates_per_step):
                    agent.update(buffer.sample(dqn_cfg.batch_size, mirror))
            if callback is not None and (phase_steps // n) % callback_every == 0:
                callback(phase, env_steps, agent)
            if (
                validation is not None
                and phase == n_phases
                and len(buffer) >= dqn_cfg.learning_starts
                and (phase_steps // n) % cfg.validation_every == 0
            ):
                figures = validation.run(agent, phase)
                figures.update(phase=phase, env_steps=env_steps, updates=agent.n_updates)
                state = {k: v.clone() for k, v in agent.online.state_dict().items()}
                snapshots.append((figures, state))  # ~10 kB each
            if window.full:
                moving_average = window.mean
                if moving_average >= threshold:
                    reached = True
                    break
            if progress and (phase_steps // n) % 100 == 0 and window.count:
                bar.set_postfix(phase=phase, avg=f"{window.mean:.0f}", refresh=False)
            bar.update(n)
        if window.count and not window.full:
            moving_average = window.mean
        message = _phase_end_message(
            phase, threshold, reached, budget, phase_steps, moving_average, cfg.return_window
        )
        log.info(message)
        if progress:
            bar.write(message)
        phases.append(
            PhaseRecord(
                phase=phase,
                threshold=cfg.phase_thresholds[phase - 1],
                env_steps=phase_steps,
                episodes=phase_episodes,
                updates=agent.n_updates - updates_before,
                wall_s=time.perf_counter() - t_phase,
                moving_average=moving_average,
                reached_threshold=reached,
                message=message,
            )
        )
        if log_csv is not None:
            write_episode_csv(Path(log_csv), episodes.columns())
    bar.close()
    best = None
    if snapshots:
        best, best_state = snapshots[select_snapshot([f for f, _ in snapshots])]
        agent.online.load_state_dict(best_state)
        message = (
            f"kept the greedy snapshot after {best['env_steps']:,} env steps: on "
            f"{cfg.validation_starts} random starts {best['success_rate']:.1%} docked; in the "
            f"task's box {best['precise_rate']:.1%} within 2 cm and 3°, mean offsets "
            f"{best['mae_x_cm']:.2f} cm, {best['mae_theta_deg']:.2f}°"
        )
        log.info(message)
        if progress:
            print(message)
    return CurriculumResult(
        agent=agent,
        config=cfg,
        docking_config=task,
        phases=phases,
        episodes=episodes.columns(),
        wall_s=time.perf_counter() - t_start,
        env_steps=env_steps,
        updates=agent.n_updates,
        selected=best,
        snapshots=snapshots,
    )
