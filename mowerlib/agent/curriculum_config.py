"""The curriculum trainer's settings (`CurriculumConfig`) and `mowerlib train --set` parsing.

Its own module so that the trainer (`mowerlib.agent.trainer`) and the entry point
(`mowerlib.agent.curriculum`) both import it without importing each other.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from mowerlib.agent.dqn import DQNConfig
from mowerlib.agent.perturb import PerturbationConfig
from mowerlib.core import MAX_EPISODE_STEPS, WIDE_START_BOX, observation_size
from mowerlib.core.dynamics import DynamicsRanges, load_dynamics_ranges
from mowerlib.reality import RealityConfig, check_coast_at_line

__all__ = ["CurriculumConfig", "parse_settings"]


@dataclass(frozen=True)
class CurriculumConfig:
    """The curriculum trainer's settings; `dqn` holds the learner's. Each tuned default's
    record and rule: benchmarks/tuning/RECORDS.md."""

    num_envs: int = 256
    """sub-envs of the vector env stepped in lockstep (one update each step: one per 256 env
    steps). 512 (half the updates, the same env steps) does not replace it by its rule: MAE θ
    43 % above (MAE X equal), results/tuning/half_updates.json"""
    max_episode_steps: int = MAX_EPISODE_STEPS
    """time limit (a truncation, bootstrapped)"""
    start_x_m: tuple[float, float] | None = WIDE_START_BOX.x_m
    """training start X ~ U(low, high), m; None: the docking config's (the paper's ±0.2 m)"""
    start_y_m: tuple[float, float] | None = WIDE_START_BOX.y_m
    """training start Y ~ U(low, high), m; None: the docking config's (±0.2 m)"""
    start_theta_deg: tuple[float, float] | None = WIDE_START_BOX.theta_deg
    """training start θ ~ U(low, high), deg; None: the docking config's (±30°). The wider box
    stays by the agent rule (max θ 4.79° against 7.37° for the paper's box):
    results/tuning/training_box_five_agents.json"""
    phase_thresholds: tuple[float | None, ...] = (-260.0, -130.0, -150.0, None)
    """moving-average episode return (over `return_window` episodes of the phase) that ends
    each phase; None: the phase runs its whole budget (phase 4: `select_best_policy` keeps
    its best snapshot). Chosen from five seeds' curves at fixed budgets; they stay by the
    agent rule against every phase to its budget: results/tuning/phase_thresholds_five.json"""
    phase_max_env_steps: tuple[int, ...] = (2_500_000, 2_500_000, 2_500_000, 6_000_000)
    """env steps (summed over sub-envs) after which a phase ends even below its threshold;
    the final phase's budget is where the precision comes from (the best snapshots came
    2–5M steps into it). Half of it (3M, the decay over it) does not replace it by its rule:
    MAE X 7.8 % above (MAE θ 8.7 % below), results/tuning/final_phase_3m.json"""
    return_window: int = 1000
    """episodes in the moving average"""
    perturb_readings: bool = False
    """train on perturbed readings (Gaussian noise, dropped detections; see `perturbation`).
    Off: by the agent rule (MAE X 0.48 against 0.42 cm),
    results/tuning/agent_defaults_perturbed_five.json"""
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    """the perturbation's levels when `perturb_readings`"""
    train_reality: RealityConfig | None = None
    """train (and validate) with the reality model's actuation in the env (latency, gain
    error, noise, deadband; `mowerlib.sim.actuation`); run such an agent without latency
    compensation. None: the paper's simulator. Off: 77 % docked against 100 %,
    results/tuning/train_reality.json"""
    train_dynamics: DynamicsRanges | None = None
    """train with drive dynamics drawn per mower and episode from these ranges
    (`mowerlib.core.dynamics`; preset `mujoco-ranges`: the MuJoCo mower's step responses,
    never its docking trials, widened ×2); the validation draws from them too. None: the
    ideal unicycle. Off: on plants from the ranges MAE θ 2.78° against 0.75°
    (results/tuning/train_dynamics.json), 1.16° with the command in the observation and
    the reality model (results/tuning/dynamics_commands_dynamics.json)"""
    observation_commands: int = 0
    """the last k commands sent beside the three readings (`mowerlib.core.task`): with a
    latency in training (`train_reality`) the command in flight is part of the state. 0 (the
    paper's) by its rule: through the default loop 99.93 % docked, MAE θ 0.89° against 100 %,
    0.76° (plain loop: 100 % against 78 %), results/tuning/observation_commands_dynamics.json"""
    coast_at_line: bool = False
    """with `train_reality`'s latency: an episode that reaches the line ends where the mower
    comes to rest, the commands in flight still executed (through the same actuation model),
    as the paper's stop rule leaves it (the stop is sent when the reading shows the line);
    its final reading, reward and validation pose are the rest pose's. False: the episode
    ends at the crossing (the paper's simulator)"""
    dock_y_tolerance_m: float | None = None
    """the docking bonus only for a stop less than this far past the line (on the readings' v,
    `RewardConfig.dock_v_tolerance`); None: the paper's reward, which does not look at Y at
    the end"""
    speeds_m_s: tuple[float, ...] | None = None
    """the action table's forward speeds, m/s, each with the docking config's steering rates
    (`action_grid`); None: the docking config's table (0.05, 0.1, 0.2 m/s). The slowest speed
    sets how close past the line the paper's stop rule can rest (one to two periods of it).
    Neither 0.03 beside 0.05 nor in its place replaces the coasting recipe by its rule (some
    seeds learn worse policies): results/tuning/slow_speed.json, slow_speed_three.json"""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """the Double DQN learner"""
    observation_u_scale: float | None = 0.05
    """the network's input scale for the u (lateral) readings; None: their spread over the
    task envelope (~0.2, `observation_normalization`). 0.05 magnifies the last centimetre
    (1 cm of X moves u1 by 0.02): the seeds stalled at ~1 cm reached millimetres"""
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
    final_phase_patience: int | None = None
    """end the final phase once the snapshot `select_snapshot` keeps has not changed over
    this many validations in a row (`mowerlib.agent.validation.patience_stop`); None: the
    final phase runs its whole budget. Needs `select_best_policy`. None by its rule: no
    patience of 5–40 keeps the whole budget's snapshot on all of agent seeds 0–4 (seed 4's
    is the 72nd of 93, after the 25th had stayed the kept one over 45 validations),
    results/tuning/final_phase_stop.json"""
    seed: int = 0
    """seeds the env; the learner is seeded by `dqn.seed`"""

    @classmethod
    def for_run(
        cls,
        seed: int = 0,
        num_envs: int | None = None,
        phase_max_env_steps: int | tuple[int, ...] | None = None,
        learning_starts: int | None = None,
        perturb_readings: bool = False,
        train_reality: RealityConfig | None = None,
        train_dynamics: DynamicsRanges | str | None = None,
    ) -> CurriculumConfig:
        """The defaults with a run's overrides: `seed` seeds the env and the learner; None
        keeps a default; one `phase_max_env_steps` number applies to every phase;
        `train_dynamics` as `load_dynamics_ranges` takes it (a preset name, a JSON file)."""
        dynamics = None if train_dynamics is None else load_dynamics_ranges(train_dynamics)
        config = cls(seed=seed, perturb_readings=perturb_readings, train_reality=train_reality,
                     train_dynamics=dynamics)  # fmt: skip
        dqn = dataclasses.replace(config.dqn, seed=seed)
        if learning_starts is not None:
            dqn = dataclasses.replace(dqn, learning_starts=int(learning_starts))
        changes: dict = {"dqn": dqn}
        if num_envs is not None:
            changes["num_envs"] = int(num_envs)
        if phase_max_env_steps is not None:
            steps = phase_max_env_steps
            if isinstance(steps, int):
                steps = (steps,) * len(config.phase_thresholds)
            changes["phase_max_env_steps"] = tuple(int(s) for s in steps)
        return dataclasses.replace(config, **changes)

    def with_settings(self, settings: Mapping[str, Any]) -> CurriculumConfig:
        """This config with `settings` changed, for tuning studies (`mowerlib train --set`):
        a field's name, or `dqn.<field>` for the learner's; lists become tuples;
        `train_dynamics` as `load_dynamics_ranges` takes it (a preset name, a JSON file, a
        checkpoint's fields). An unknown name is an error that lists the known ones."""
        top = sorted({f.name for f in dataclasses.fields(self)} - {"dqn"})
        learner = sorted(f.name for f in dataclasses.fields(DQNConfig))
        changes: dict[str, Any] = {}
        dqn_changes: dict[str, Any] = {}
        for name, value in settings.items():
            value = tuple(value) if isinstance(value, list) else value
            if name == "train_dynamics" and value is not None:
                value = load_dynamics_ranges(value)
            if name.startswith("dqn.") and name[4:] in learner:
                dqn_changes[name[4:]] = value
            elif name in top:
                changes[name] = value
            else:
                raise ValueError(f"unknown setting {name!r}: give a CurriculumConfig field "
                                 f"({', '.join(top)}) or dqn.<field> ({', '.join(learner)})")
        if dqn_changes:
            changes["dqn"] = dataclasses.replace(self.dqn, **dqn_changes)
        return dataclasses.replace(self, **changes)

    def __post_init__(self) -> None:
        if len(self.phase_thresholds) != len(self.phase_max_env_steps):
            raise ValueError(
                f"phase_thresholds ({len(self.phase_thresholds)}) and phase_max_env_steps "
                f"({len(self.phase_max_env_steps)}) must give one value per phase"
            )
        if self.train_dynamics is not None and not isinstance(self.train_dynamics,
                                                              DynamicsRanges):  # fmt: skip
            raise ValueError(f"train_dynamics must be DynamicsRanges or None (a preset name or "
                             f"file goes through load_dynamics_ranges), got "
                             f"{self.train_dynamics!r}")  # fmt: skip
        observation_size(self.observation_commands)  # an integer ≥ 0, or its error
        if self.perturb_readings and self.observation_commands:
            raise ValueError(
                "perturb_readings perturbs an observation of readings only; with "
                f"observation_commands={self.observation_commands} set it False (or the "
                "commands to 0)"
            )
        if self.final_phase_patience is not None and (
            not self.select_best_policy or self.final_phase_patience < 1
        ):
            raise ValueError(
                "final_phase_patience counts validations of the kept snapshot: give an "
                f"integer ≥ 1 with select_best_policy=True (or None), got "
                f"{self.final_phase_patience!r} with select_best_policy={self.select_best_policy}"
            )
        if self.coast_at_line:
            check_coast_at_line(self.train_reality, self.train_dynamics, "train_reality",
                                "train_dynamics")  # fmt: skip
        if self.dock_y_tolerance_m is not None and not self.dock_y_tolerance_m > 0:
            raise ValueError(f"dock_y_tolerance_m must be a distance > 0 m (or None), got "
                             f"{self.dock_y_tolerance_m!r}")  # fmt: skip
        if self.speeds_m_s is not None:
            _check_speeds(self.speeds_m_s, self.train_reality)
        if self.num_envs < 1 or self.return_window < 1:
            raise ValueError(
                f"num_envs and return_window must be ≥ 1, got {self.num_envs}, {self.return_window}"
            )


def _check_speeds(given, reality: RealityConfig | None) -> None:
    """Refuse a `speeds_m_s` table that is not increasing finite forward speeds, each once,
    the slowest at or above `reality`'s deadband (the actuation zeroes speeds below it)."""
    speeds = tuple(given)
    if not speeds:
        raise ValueError("speeds_m_s must name at least one forward speed (e.g. [0.03, 0.1, "
                         "0.2]) or be None; got an empty table")  # fmt: skip
    bad = [v for v in speeds if isinstance(v, bool) or not isinstance(v, numbers.Real)
           or not math.isfinite(v) or v <= 0]  # fmt: skip
    if bad:
        raise ValueError(f"speeds_m_s must be finite speeds > 0 m/s, got {bad!r} in {given!r}")
    if len(set(speeds)) != len(speeds):
        raise ValueError(f"speeds_m_s must name each speed once, got {given!r}")
    if list(speeds) != sorted(speeds):
        raise ValueError(f"speeds_m_s must be in increasing order, got {given!r}")
    deadband = 0.0 if reality is None else reality.deadband_m_s
    if speeds[0] < deadband:
        raise ValueError(f"speeds_m_s's slowest, {speeds[0]} m/s, is below train_reality's "
                         f"deadband of {deadband} m/s, which zeroes it: give speeds at or "
                         f"above it")  # fmt: skip


def parse_settings(texts: list[str]) -> dict[str, Any]:
    """`NAME=VALUE` texts (`mowerlib train --set`) as settings for `with_settings`, each
    value read as JSON (a bare word stays a string)."""
    settings = {}
    for text in texts:
        name, sep, value = text.partition("=")
        if not sep or not name:
            raise ValueError(f"--set takes NAME=VALUE (e.g. dqn.tau=0.005), got {text!r}")
        try:
            settings[name] = json.loads(value)
        except json.JSONDecodeError:
            settings[name] = value
    return settings
