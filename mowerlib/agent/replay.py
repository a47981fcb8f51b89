"""A preallocated numpy replay buffer whose rewards can be relabelled for a new phase.

Each transition stores what the Double DQN update needs — obs, action, reward, next_obs and
`terminated` (the no-bootstrap flag; a time-limit truncation is stored as not terminated, so
it bootstraps) — plus what the curriculum reward is a function of: the true reading after
the step (`next_reading`, the newest reading of the noise-free next observation) and how
the episode ended there (`end_kind`). `relabel` recomputes every stored reward from those two
with `curriculum_reward`, so a phase change keeps the buffer.

`next_reading` is stored apart from `next_obs` because, when training on perturbed readings,
the agent sees noisy observations while the reward stays the env's (the true reading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mowerlib.core import READING_SIZE, mirror_signs, newest_reading, observation_commands_of
from mowerlib.core.reward import CurriculumPhase, RewardConfig, curriculum_reward

__all__ = ["ReplayBuffer", "ReplayBatch", "mirror_permutation"]


def mirror_permutation(action_table: np.ndarray, geometry=None) -> np.ndarray:
    """Action index → the index of its mirror image (v, −ω), shape (A,).

    The docking task is left–right symmetric when the camera sits on the station's axis: the
    mirror pose (−X, Y, −θ) reads (−u1, v1, −u2, v2), and (v, −ω) drives it to the mirror of
    where (v, ω) drives the original; the reward depends on |u| and v only. Raises ValueError
    when the action table, or the `geometry` (checked numerically), is not symmetric.
    """
    table = np.asarray(action_table, dtype=float)
    mirrored = table * np.array([1.0, -1.0])
    dist = np.abs(mirrored[:, None, :] - table[None, :, :]).sum(axis=-1)  # (A, A)
    perm = dist.argmin(axis=1)
    if not np.all(dist[np.arange(len(table)), perm] < 1e-9):
        raise ValueError("the action table has no mirror image (v, −ω) for every (v, ω)")
    if geometry is not None:
        rng = np.random.default_rng(0)
        poses = rng.uniform([-0.3, -0.3, -0.6], [0.3, 1.0, 0.6], size=(256, 3))
        a = geometry.marker_centers(poses) * np.array([-1.0, 1.0, -1.0, 1.0])
        b = geometry.marker_centers(poses * np.array([-1.0, 1.0, -1.0]))
        if not np.allclose(a, b, atol=1e-9):
            raise ValueError(
                "the camera geometry is not left–right symmetric (camera off the station's "
                "axis, yawed or rolled): mirror augmentation does not apply"
            )
    return perm


@dataclass
class ReplayBatch:
    """A sampled batch, numpy arrays of length B."""

    obs: np.ndarray  # (B, obs_size) float32
    action: np.ndarray  # (B,) int64
    reward: np.ndarray  # (B,) float32, env units (unscaled)
    next_obs: np.ndarray  # (B, obs_size) float32
    terminated: np.ndarray  # (B,) float32, 1 = do not bootstrap


class ReplayBuffer:
    """A ring buffer of `capacity` transitions; `add` takes batches (one row per sub-env)."""

    def __init__(self, capacity: int, obs_size: int = 12, seed: int | None = 0) -> None:
        if not isinstance(capacity, int | np.integer) or capacity < 1:
            raise ValueError(f"capacity must be a positive integer, got {capacity!r}")
        self.capacity = int(capacity)
        self.obs_size = int(obs_size)
        # One packed float32 row per transition, so a sample is one gather:
        # [obs (obs_size) | next_obs (obs_size) | reward | terminated | action]
        self._row = 2 * obs_size + 3
        self._data = np.zeros((self.capacity, self._row), dtype=np.float32)
        self.obs = self._data[:, :obs_size]  # (C, obs_size) views into the packed rows
        self.next_obs = self._data[:, obs_size : 2 * obs_size]
        self.reward = self._data[:, 2 * obs_size]  # (C,) env units
        self.terminated = self._data[:, 2 * obs_size + 1]  # (C,) 1 = no bootstrap
        self._action = self._data[:, 2 * obs_size + 2]  # (C,) stored as float (exact)
        # u1, u2 of every reading and ω of every command (`mowerlib.core.task.mirror_signs`)
        # of obs and next_obs: the numbers a mirror image negates
        signs = mirror_signs(observation_commands_of(obs_size))
        u = [c for c, sign in enumerate(signs) if sign < 0]
        self._u_columns = np.array(u + [obs_size + c for c in u])
        self._mirror_sign = np.ones((2, self._row), dtype=np.float32)  # row 1: a mirror image
        self._mirror_sign[1, self._u_columns] = -1.0
        self.next_reading = np.zeros((self.capacity, READING_SIZE), dtype=np.float32)
        self.end_kind = np.zeros(self.capacity, dtype=np.int8)
        self._next = 0  # index of the next write
        self._size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self._size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        end_kind: np.ndarray,
        next_reading: np.ndarray | None = None,
    ) -> None:
        """Store N transitions (each argument has N rows). `next_reading` defaults to the
        newest reading of `next_obs` (right when the observations are noise-free)."""
        n = len(action)
        if n > self.capacity:
            raise ValueError(f"cannot add {n} transitions to a buffer of capacity {self.capacity}")
        if next_reading is None:
            next_reading = newest_reading(next_obs)
        idx = (self._next + np.arange(n)) % self.capacity  # (N,)
        self.obs[idx] = obs
        self._action[idx] = action
        self.reward[idx] = reward
        self.next_obs[idx] = next_obs
        self.terminated[idx] = terminated
        self.end_kind[idx] = end_kind
        self.next_reading[idx] = next_reading
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self._size + n, self.capacity)

    def sample(self, batch_size: int, mirror: np.ndarray | None = None) -> ReplayBatch:
        """`batch_size` transitions drawn uniformly with replacement (seeded).

        `mirror`: the action permutation of the task's left–right mirror image (see
        `mirror_permutation`); when given, each sampled transition is replaced by its mirror
        image with probability 1/2 (every u negated, ω negated, in the action and in the
        commands an observation holds; the reward is unchanged).
        """
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self._size, size=batch_size)  # (B,)
        rows = self._data.take(idx, axis=0)  # (B, 2·obs_size + 3), a copy
        k = self.obs_size
        action = rows[:, 2 * k + 2].astype(np.int64)  # (B,)
        if mirror is not None:
            flip = self.rng.random(batch_size) < 0.5  # (B,)
            rows *= self._mirror_sign[flip.view(np.uint8)]  # every u negated on flipped rows
            action = np.where(flip, mirror[action], action)
        # contiguous copies: torch runs several times slower on strided views of the rows
        return ReplayBatch(
            obs=np.ascontiguousarray(rows[:, :k]),
            action=action,
            reward=np.ascontiguousarray(rows[:, 2 * k]),
            next_obs=np.ascontiguousarray(rows[:, k : 2 * k]),
            terminated=np.ascontiguousarray(rows[:, 2 * k + 1]),
        )

    @property
    def action(self) -> np.ndarray:
        """(C,) int64 action indices of the stored transitions (a copy)."""
        return self._action.astype(np.int64)

    def relabel(
        self, phase: CurriculumPhase, target_v: tuple[float, float], reward_config: RewardConfig
    ) -> None:
        """Recompute every stored reward for curriculum `phase` from the stored next reading
        and end kind (the same function the env uses)."""
        n = self._size
        if n == 0:
            return
        reward, _ = curriculum_reward(
            self.next_reading[:n], self.end_kind[:n], phase, target_v, reward_config
        )
        self.reward[:n] = reward
