"""The four-phase curriculum trainer (Section III-B of the paper) and Fig. 4.

Phases 1–4 run in order on the numpy vector env. A phase ends when the moving average of
the last `return_window` episode returns (episodes of that phase only) reaches the phase's
threshold, or when its env-step budget runs out; the log says which. On a phase change the
replay buffer is relabelled with the new phase's reward instead of being thrown away, and the
sub-envs are reset so that no episode mixes two rewards.

How the default thresholds were chosen: see `CurriculumConfig.phase_thresholds`.
"""

from __future__ import annotations

import csv
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from mowerlib.agent.dqn import DoubleDQN, DQNConfig, epsilon_at
from mowerlib.agent.network import observation_normalization
from mowerlib.agent.perturb import PerturbationConfig, ReadingPerturbation
from mowerlib.agent.replay import ReplayBuffer, mirror_permutation
from mowerlib.geometry import Geometry
from mowerlib.sim import DockingConfig, EndKind, MowerDockingVectorEnv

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
    "SUCCESS_X_M",
    "SUCCESS_THETA_DEG",
]

log = logging.getLogger(__name__)

SUCCESS_X_M = 0.04  # the paper's success: |X| < 4 cm at the stop ...
SUCCESS_THETA_DEG = 7.0  # ... and |θ| < 7°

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


@dataclass(frozen=True)
class CurriculumConfig:
    """The curriculum trainer's settings; `dqn` holds the learner's."""

    num_envs: int = 256
    """sub-envs of the vector env stepped in lockstep"""
    max_episode_steps: int = 300
    """time limit (a truncation, bootstrapped)"""
    phase_thresholds: tuple[float, ...] = (-400.0, -300.0, 0.0, 60.0)
    """moving-average episode return that ends each phase. Chosen from runs with these
    defaults: a phase-1 policy that reliably drives to Y = 1 m scores about −370 (the
    penalties of a fast, roughly centered approach), so −400 ends phase 1 once the mower
    docks instead of failing; in phase 2 a policy that stops in the neutral zone scores about
    −280; phases 3–4 require most stops to earn the 150 bonus (ε-greedy exploration costs a
    few), which is what produces millimetre final errors."""
    phase_max_env_steps: tuple[int, ...] = (3_000_000, 3_000_000, 4_000_000, 6_000_000)
    """env steps (summed over sub-envs) after which a phase ends even below its threshold"""
    return_window: int = 1000
    """episodes in the moving average"""
    perturb_readings: bool = False
    """train on perturbed readings (Gaussian noise, dropped detections); see `perturbation`"""
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    """the perturbation's levels when `perturb_readings`"""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """the Double DQN learner"""
    mirror_augmentation: bool = True
    """replace each sampled transition by its left–right mirror image with probability 1/2
    (the task is symmetric; see `mirror_permutation`): twice the data, and no left/right bias"""
    select_best_policy: bool = True
    """keep the final phase's best greedy snapshot (by validation return) as the result,
    rather than the weights of its last update: the greedy policy of a DQN jitters from one
    update to the next, and this picks a good moment, as the paper's return threshold does"""
    validation_starts: int = 256
    """random start poses (fixed, seeded, from the training distribution) of the validation"""
    validation_every: int = 100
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
    threshold: float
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
            "phases": [vars(p).copy() for p in self.phases],
            "selected": self.selected,
        }


class _EpisodeLog:
    """Collects finished episodes as arrays (cheap per step), exposes them by column."""

    def __init__(self) -> None:
        self._chunks: list[dict[str, np.ndarray]] = []

    def add(self, **columns: np.ndarray) -> None:
        self._chunks.append(columns)

    def columns(self) -> dict[str, np.ndarray]:
        if not self._chunks:
            return {name: np.zeros(0) for name in EPISODE_LOG_COLUMNS}
        return {
            name: np.concatenate([c[name] for c in self._chunks]) for name in EPISODE_LOG_COLUMNS
        }


def _write_episode_csv(path: Path, episodes: dict[str, np.ndarray]) -> Path:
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


def approach_potential(docking: DockingConfig, gamma: float, speed_m_s: float | None = None):
    """Φ(obs): the discounted return (v-tracking penalties only) of driving straight at full
    speed from the observed distance, looked up by the newest v1 reading. Any Φ leaves the
    optimal policy unchanged; this one is close to V, so the learner fits the small rest."""
    geometry = Geometry(docking.geometry)
    step = (speed_m_s or float(docking.action_array[:, 0].max())) * docking.dt_s  # m per step
    target_y = float(geometry.target_pose[1])
    ys = np.arange(target_y - 3.0, target_y, step / 4)  # start distances, 3 m of approach
    tr = geometry.target_readings
    w = docking.reward.tracking_weight
    values = np.zeros(len(ys))
    for i, y0 in enumerate(ys):
        path = y0 + step * np.arange(1, int(np.ceil((target_y - y0) / step)) + 1)
        path = path[path < target_y]  # the docking step itself is not penalized on axis
        r = geometry.marker_centers(np.stack([0 * path, path, 0 * path], axis=1))
        pen = w * (np.abs(r[:, 1] - tr[1]) + np.abs(r[:, 3] - tr[3]))
        values[i] = -np.sum(gamma ** np.arange(len(pen)) * pen)
    v1 = geometry.marker_centers(np.stack([0 * ys, ys, 0 * ys], axis=1))[:, 1]
    order = np.argsort(v1)
    v1, values = v1[order], values[order]

    def potential(obs: np.ndarray) -> np.ndarray:
        return np.interp(obs[:, -3], v1, values).astype(np.float32)  # newest v1

    return potential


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


class GreedyValidation:
    """Greedy episodes from fixed random starts, for picking the best snapshot of a phase.

    The starts are drawn once (seeded) from the training start distribution — not the
    paper90 grid, which stays a held-out test. Readings are perfect.
    """

    def __init__(self, docking: DockingConfig, n_starts: int, seed, max_episode_steps: int) -> None:
        rng = np.random.default_rng(seed)
        low, high = docking.start_low_high()
        poses = rng.uniform(low, high, size=(n_starts, 3))  # (N, 3) m, m, rad
        poses[:, 2] = np.degrees(poses[:, 2])  # the env's pose option takes degrees
        self.poses = poses
        self.max_episode_steps = max_episode_steps
        self.venv = MowerDockingVectorEnv(n_starts, max_episode_steps, config=docking)
        self.target_y = float(self.venv.geometry.target_pose[1])
        self._workspace: dict = {}

    def run(self, agent: DoubleDQN, phase: int) -> tuple[float, float]:
        """(mean return under `phase`'s reward, success rate) of the greedy policy."""
        venv = self.venv
        obs, _ = venv.reset(options={"pose": self.poses, "phase": phase})
        n = len(self.poses)
        total = np.zeros(n)
        success = np.zeros(n, dtype=bool)
        running = np.ones(n, dtype=bool)
        for _ in range(self.max_episode_steps):
            obs, reward, terminated, truncated, info = venv.step(
                agent.act(obs, 0.0, self._workspace)
            )
            total += np.where(running, reward, 0.0)
            done = (terminated | truncated) & running
            if done.any():
                pose = info["final_pose"]
                success |= (
                    done
                    & (info["end_kind"] == EndKind.DOCKED)
                    & (np.abs(pose[:, 0]) < SUCCESS_X_M)
                    & (np.abs(np.degrees(pose[:, 2])) < SUCCESS_THETA_DEG)
                )
                running &= ~done
                if not running.any():
                    break
        return float(total.mean()), float(success.mean())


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
    venv = MowerDockingVectorEnv(
        num_envs=n, max_episode_steps=cfg.max_episode_steps, curriculum_phase=1, config=docking
    )
    geometry = Geometry(docking.geometry)
    target_v = (float(geometry.target_readings[1]), float(geometry.target_readings[3]))
    target_y = float(geometry.target_pose[1])
    obs_mean, obs_scale = observation_normalization(geometry)
    potential = approach_potential(docking, dqn_cfg.gamma) if dqn_cfg.potential_shaping else None
    agent = DoubleDQN(dqn_cfg, docking.action_array, obs_mean, obs_scale, potential)
    obs_size = venv.single_observation_space.shape[0]
    buffer = ReplayBuffer(dqn_cfg.buffer_size, obs_size, seed=[dqn_cfg.seed, 2])
    mirror = mirror_permutation(docking.action_array, geometry) if cfg.mirror_augmentation else None
    perturb = (
        ReadingPerturbation(cfg.perturbation, n, seed=[cfg.seed, 3])
        if cfg.perturb_readings
        else None
    )
    episodes = _EpisodeLog()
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
        GreedyValidation(docking, cfg.validation_starts, [cfg.seed, 5], cfg.max_episode_steps)
        if cfg.select_best_policy
        else None
    )
    best: dict | None = None
    best_state: dict | None = None
    obs, _ = venv.reset(seed=cfg.seed)
    for phase in range(1, n_phases + 1):
        t_phase = time.perf_counter()
        updates_before = agent.n_updates
        if phase > 1:
            venv.curriculum_phase = phase
            buffer.relabel(docking.reward.phase(phase), target_v, docking.reward)
            obs, _ = venv.reset()
        agent_obs = perturb.reset(obs) if perturb is not None else obs
        threshold = float(cfg.phase_thresholds[phase - 1])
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
                pose = info["final_pose"][done]  # (M, 3)
                ends = info["end_kind"][done]
                x_err, theta_err = pose[:, 0], np.degrees(pose[:, 2])
                success = (
                    (ends == EndKind.DOCKED)
                    & (np.abs(x_err) < SUCCESS_X_M)
                    & (np.abs(theta_err) < SUCCESS_THETA_DEG)
                )
                episodes.add(
                    phase=np.full(len(finished), phase),
                    global_step=np.full(len(finished), env_steps),
                    episode_return=finished.copy(),
                    episode_length=info["episode_steps"][done],
                    end_kind=ends,
                    success=success.astype(int),
                    x_error_cm=100.0 * x_err,
                    y_error_cm=100.0 * (pose[:, 1] - target_y),
                    theta_error_deg=theta_err,
                )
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
                mean_return, success = validation.run(agent, phase)
                if best is None or mean_return > best["validation_return"]:
                    best = {
                        "phase": phase,
                        "env_steps": env_steps,
                        "updates": agent.n_updates,
                        "validation_return": mean_return,
                        "validation_success_rate": success,
                    }
                    best_state = {k: v.clone() for k, v in agent.online.state_dict().items()}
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
        if reached:
            message = (
                f"phase {phase} ended: moving average return {moving_average:.1f} over "
                f"{cfg.return_window} episodes reached the threshold {threshold:.1f} after "
                f"{phase_steps:,} env steps"
            )
        else:
            message = (
                f"phase {phase} ended: step budget of {budget:,} env steps exhausted; moving "
                f"average return {moving_average:.1f} is BELOW the threshold {threshold:.1f}"
            )
        log.info(message)
        if progress:
            bar.write(message)
        phases.append(
            PhaseRecord(
                phase=phase,
                threshold=threshold,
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
            _write_episode_csv(Path(log_csv), episodes.columns())
    bar.close()
    if best_state is not None:
        agent.online.load_state_dict(best_state)
        message = (
            f"kept the greedy snapshot after {best['env_steps']:,} env steps (validation "
            f"return {best['validation_return']:.1f}, success "
            f"{best['validation_success_rate']:.1%} on {cfg.validation_starts} random starts)"
        )
        log.info(message)
        if progress:
            print(message)
    return CurriculumResult(
        agent=agent,
        config=cfg,
        docking_config=docking,
        phases=phases,
        episodes=episodes.columns(),
        wall_s=time.perf_counter() - t_start,
        env_steps=env_steps,
        updates=agent.n_updates,
        selected=best,
    )


def plot_training_curves(
    episodes: dict[str, np.ndarray] | str | os.PathLike,
    path: str | os.PathLike,
    window: int = 1000,
    thresholds: tuple[float, ...] | None = None,
) -> Path:
    """Fig. 4: one panel per phase, episode return and its moving average, into a PNG."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if not isinstance(episodes, dict):
        episodes = read_episode_log(episodes)
    phase = np.asarray(episodes["phase"]).astype(int)
    returns = np.asarray(episodes["episode_return"], dtype=float)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    for k, ax in enumerate(axes.flat, start=1):
        r = returns[phase == k]
        ax.set_title(f"phase {k} (reward $r^{k}$)")
        ax.set_xlabel("episode in phase")
        ax.set_ylabel("episode return")
        if len(r) == 0:
            ax.text(0.5, 0.5, "not reached", ha="center", va="center", transform=ax.transAxes)
            continue
        idx = np.arange(len(r))
        ax.plot(idx, r, ".", ms=1, alpha=0.25, color="tab:blue", label="episode")
        w = max(1, min(window, len(r)))
        avg = np.convolve(r, np.ones(w) / w, mode="valid")
        ax.plot(idx[w - 1 :], avg, color="tab:red", lw=1.5, label=f"moving average ({w})")
        if thresholds is not None and k <= len(thresholds):
            ax.axhline(thresholds[k - 1], color="k", ls="--", lw=1, label="threshold")
        lo, hi = np.percentile(r, [1, 100])
        ax.set_ylim(lo - 0.05 * (hi - lo + 1), hi + 0.05 * (hi - lo + 1))
        ax.legend(loc="lower right", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
