"""The docking environment vectorized with numpy: N mowers stepped as arrays.

Same dynamics, readings, terminations and rewards as `MowerDockingEnv` (tested step for
step), with the geometry observation source only (the training fast path). Autoreset is
`SAME_STEP`: when a sub-env ends, `step` returns the first observation of its next episode
and puts the final one in `info["final_obs"]` (rows valid where `info["_final_obs"]`), with
the final true pose in `info["final_pose"]`.

Throughput notes: state is kept as separate contiguous (N,) arrays and geometry runs with the
batch axis last (numpy is several times slower on short strided inner axes); random start
poses are drawn in blocks together with their first observations.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mowerlib.core import (
    COMMAND_SIZE,
    HISTORY_LENGTH,
    MAX_EPISODE_STEPS,
    OBSERVATION_SIZE,
    READING_SIZE,
    CurriculumPhaseMixin,
    DockingConfig,
    EndKind,
    normalized_commands,
    observation_size,
    readings_from_boxes,
    reward_terms,
    step_end,
)
from mowerlib.core.dynamics import DynamicsConfig, DynamicsRanges
from mowerlib.core.kinematics import advance, arc_terms
from mowerlib.geometry import Geometry
from mowerlib.reality import RealityConfig, check_coast_at_line
from mowerlib.sim.actuation import VectorActuation, VectorDynamics
from mowerlib.sim.env import check_pose_option

__all__ = ["MowerDockingVectorEnv"]


class MowerDockingVectorEnv(CurriculumPhaseMixin, VectorEnv):
    """`num_envs` docking envs in lockstep; see `MowerDockingEnv` for the specification.

    `info` (arrays over sub-envs): `pose` (N, 3) true pose after the step (before autoreset),
    `readings` (N, 4), `reward_terms` (name → (N,)), `end_kind` (N,), `final_obs` (N, 12) and
    its mask `_final_obs`, `final_pose` (N, 3), `episode_steps` (N,) at the end.

    `reality`, a training option: the mowers execute their commands through the reality
    model's latency, gain error, noise and deadband (`mowerlib.sim.actuation`); the draws
    come from the env's generator. None (the default) is the paper's simulator, step for
    step the same as `MowerDockingEnv`.

    `dynamics`, a training option: the drive dynamics (`mowerlib.core.dynamics`) between
    what the motors execute (the command, or the reality model's actuation of it) and the
    kinematic step, each mower at rest at its episode's start: a `DynamicsConfig` (fixed),
    or `DynamicsRanges` (each mower's config drawn at each of its episode starts from the
    env's generator, after the reality model's draws). None (the default): no dynamics, every
    output bit for bit as without the option (tests/test_train_dynamics.py).

    `observation_commands` = k: each observation also holds the last k commands sent
    (`mowerlib.core.task`; zeros at an episode's start), `observation_size(k)` numbers.

    `coast_at_line` (with a `reality` of latency ≥ 1, no `dynamics`): an episode that reaches
    the line ends where the mower comes to rest, the commands in flight executed
    (`VectorActuation.coast`); the final reading, reward and pose are the rest pose's.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 5,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        curriculum_phase: int = 1,
        config: DockingConfig | None = None,
        render_mode: str | None = None,
        reality: RealityConfig | None = None,
        dynamics: DynamicsConfig | DynamicsRanges | None = None,
        observation_commands: int = 0,
        coast_at_line: bool = False,
    ) -> None:
        if not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if not isinstance(max_episode_steps, int | np.integer) or max_episode_steps < 1:
            raise ValueError(
                f"max_episode_steps must be a positive integer, got {max_episode_steps!r}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = config if config is not None else DockingConfig()
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = render_mode
        self.geometry = Geometry(self.config.geometry)
        self._phase_params = self.config.reward.phase(curriculum_phase)
        self._curriculum_phase = int(curriculum_phase)

        table = self.config.action_array
        # per-action constants of the exact arc step (mowerlib.core.kinematics)
        self._chord, self._half_turn, self._turn = arc_terms(
            table[:, 0], table[:, 1], self.config.dt_s
        )
        self._n_actions = len(table)
        self._v, self._w = table[:, 0].copy(), table[:, 1].copy()
        if reality is not None and not isinstance(reality, RealityConfig):
            raise ValueError(f"reality must be a RealityConfig or None, got {reality!r}")
        self.reality = reality
        self._actuation = (
            VectorActuation(reality, self.num_envs, self.config.dt_s) if reality else None
        )
        self.dynamics = dynamics
        self._dynamics = VectorDynamics(dynamics, self.num_envs) if dynamics is not None else None
        if coast_at_line:
            check_coast_at_line(reality, dynamics)
        self.coast_at_line = bool(coast_at_line)
        self.single_action_space = spaces.Discrete(len(table))
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        size = observation_size(observation_commands)
        self.observation_commands = int(observation_commands)
        # (2, A): each action's (v, ω) as the observation holds it
        self._command_rows = normalized_commands(table).T.astype(np.float32)
        self.single_observation_space = spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        self._target_v = self.geometry.target_v
        self._target_y = float(self.geometry.target_pose[1])
        n = self.num_envs
        self._x, self._y, self._th = np.zeros(n), np.zeros(n), np.zeros(n)
        self._hist = np.zeros((size, n), dtype=np.float32)  # observation history, batch axis last
        self._steps = np.zeros(n, dtype=np.int64)
        self._start_low, self._start_high = self.config.start_low_high()
        self._fixed_start: np.ndarray | None = None
        self._fixed_obs: np.ndarray | None = None
        self._pool_size = max(4096, 4 * n)
        self._pool_pose = np.zeros((0, 3))
        self._pool_obs = np.zeros((size, 0), dtype=np.float32)  # (12, K)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env. `options`: `pose` — (x m, y m, θ deg) for all, or (N, 3), used
        for this and every autoreset; `phase` — the curriculum phase from now on."""
        if isinstance(seed, list):
            raise ValueError("seed must be one int (or None) seeding the whole vector env")
        super().reset(seed=seed)
        options = self._apply_reset_options(options)
        if options.get("pose") is not None:
            poses = check_pose_option(options["pose"], self.config, self.geometry)
            if len(poses) not in (1, self.num_envs):
                raise ValueError(
                    f"options['pose'] must give 1 or num_envs={self.num_envs} poses, "
                    f"got {len(poses)}"
                )
            self._fixed_start = np.broadcast_to(poses, (self.num_envs, 3)).copy()
            self._fixed_obs = self._first_obs(self._fixed_start)
        else:
            self._fixed_start = self._fixed_obs = None
        self._pool_pose, self._pool_obs = self._pool_pose[:0], self._pool_obs[:, :0]
        self._restart(np.ones(self.num_envs, dtype=bool))
        return self._hist.T.copy(), {"pose": np.stack([self._x, self._y, self._th], axis=1)}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = self._check_actions(actions)
        cfg = self.config
        if self._dynamics is not None:
            v, w = self._v[actions], self._w[actions]
            if self._actuation is not None:
                v, w = self._actuation.velocities(v, w, self.np_random)
            arc = self._dynamics.arc(v, w, cfg.dt_s)
        elif self._actuation is None:
            arc = self._chord[actions], self._half_turn[actions], self._turn[actions]
        else:
            arc = self._actuation.execute(self._v[actions], self._w[actions], self.np_random)
        x, y, th = advance(self._x, self._y, self._th, *arc)
        planar, in_view = self._read_planar(x, y, th)  # (4, N) rows u1, v1, u2, v2; (N,)
        end_kind, _ = step_end(x, y, th, in_view, cfg, self._target_y)
        if self.coast_at_line:
            docked = np.flatnonzero(end_kind == EndKind.DOCKED)
            if len(docked):  # where they come to rest: the commands in flight still execute
                x, y, th = x.copy(), y.copy(), th.copy()
                x[docked], y[docked], th[docked] = self._actuation.coast(
                    docked, x[docked], y[docked], th[docked], self.np_random)  # fmt: skip
                planar[:, docked] = self._read_planar(x[docked], y[docked], th[docked])[0]
        terminated = end_kind != EndKind.RUNNING
        reward, terms = reward_terms(
            planar, end_kind, self._phase_params, self._target_v, cfg.reward
        )
        self._steps += 1
        truncated = ~terminated & (self._steps >= self.max_episode_steps)

        readings = planar.T  # (N, 4)
        hist = self._hist  # (12 + 2k, N): shift the history by one reading, newest last
        r = OBSERVATION_SIZE
        hist[: r - READING_SIZE] = hist[READING_SIZE:r]
        hist[r - READING_SIZE : r] = planar
        if self.observation_commands:  # ... and by one command, the one just sent last
            hist[r:-COMMAND_SIZE] = hist[r + COMMAND_SIZE :]
            hist[-COMMAND_SIZE:] = self._command_rows[:, actions]
        obs = hist.T.copy()  # (N, 12 + 2k)
        self._x, self._y, self._th = x, y, th
        pose = np.stack([x, y, th], axis=1)  # (N, 3)
        info: dict[str, Any] = {
            "pose": pose,
            "readings": readings,
            "reward_terms": terms,
            "end_kind": end_kind,
        }
        done = terminated | truncated
        if done.any():
            info["final_obs"] = obs
            info["_final_obs"] = done
            info["final_pose"] = pose
            info["episode_steps"] = self._steps.copy()
            self._restart(done)
            obs = hist.T.copy()
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The camera image of sub-env 0."""
        if self.render_mode is None:
            return None
        from mowerlib.sim.render import SimRenderer

        return SimRenderer(self.geometry).render(self._x[0], self._y[0], self._th[0])

    # ------------------------------------------------------------------ internals
    def _check_actions(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions)
        n_actions = self._n_actions
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be an integer array of shape ({self.num_envs},), got "
                f"{a.dtype} {a.shape}"
            )
        if a.min() < 0 or a.max() >= n_actions:
            bad = a[(a < 0) | (a >= n_actions)][0]
            raise ValueError(f"actions must be indices in 0..{n_actions - 1}, got {bad}")
        return a

    def _read_planar(
        self, x: np.ndarray, y: np.ndarray, th: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Readings as rows (u1, v1, u2, v2) × N clipped to [-1, 1], and whether in view (N,)."""
        boxes = self.geometry.marker_boxes_planar(x, y, th)  # (4, 2, N): u_min, v_min, u_max, v_max
        return readings_from_boxes(boxes)  # (4, N), (N,)

    def _first_obs(self, poses: np.ndarray) -> np.ndarray:
        """The history at reset for poses (K, 3), as (12 + 2k, K): the first reading three
        times, then k commands of zeros (at rest)."""
        planar, _ = self._read_planar(poses[:, 0], poses[:, 1], poses[:, 2])
        hist = np.tile(planar, (HISTORY_LENGTH, 1)).astype(np.float32)
        if not self.observation_commands:
            return hist
        rest = np.zeros((COMMAND_SIZE * self.observation_commands, len(poses)), np.float32)
        return np.concatenate([hist, rest])

    def _draw_starts(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """k start poses from the paper's distribution, with their first observations."""
        if len(self._pool_pose) < k:
            size = max(self._pool_size, k)
            new = self.np_random.uniform(self._start_low, self._start_high, size=(size, 3))
            self._pool_pose = np.concatenate([self._pool_pose, new])
            self._pool_obs = np.concatenate([self._pool_obs, self._first_obs(new)], axis=1)
        pose, obs = self._pool_pose[:k], self._pool_obs[:, :k]
        self._pool_pose, self._pool_obs = self._pool_pose[k:], self._pool_obs[:, k:]
        return pose, obs

    def _restart(self, mask: np.ndarray) -> None:
        idx = np.flatnonzero(mask)
        if self._fixed_start is not None:
            pose, obs = self._fixed_start[idx], self._fixed_obs[:, idx]
        else:
            pose, obs = self._draw_starts(len(idx))
        self._x[idx], self._y[idx], self._th[idx] = pose[:, 0], pose[:, 1], pose[:, 2]
        self._hist[:, idx] = obs
        self._steps[idx] = 0
        if self._actuation is not None:
            self._actuation.restart(idx, self.np_random)
        if self._dynamics is not None:
            self._dynamics.restart(idx, self.np_random)
