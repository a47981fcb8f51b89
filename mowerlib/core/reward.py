"""The paper's four-phase curriculum reward, returned as named terms.

For phase i with constants (c1, c2) and bonus R (Section III-B of the paper):

- Y ≥ 1 m and |u1|, |u2| < c1:    R
- Y ≥ 1 m and |u1|, |u2| < 2·c1:  0
- otherwise (every other step, the final one included):
      −(10·|v1 − v1⁰| + 10·|v2 − v2⁰| + c2·|u1| + c2·|u2|)

where v1⁰, v2⁰ are the markers' v at the target pose. The reward depends only on the reading
after the step and on how the episode ended there (`EndKind`), so stored transitions can be
relabelled when the phase changes.

One term is ours, not the paper's: `failure`, a one-off penalty when an episode ends because
a marker left the image or the mower left the workspace. Without it, leaving the image early
ends the stream of per-step penalties and becomes the best "policy" a learner can find (the
paper's hardware runs had no such exit). Set `failure_penalty=0` for the paper's reward alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from mowerlib.core.ops import ARRAY
from mowerlib.core.task import READING_SIZE, EndKind

__all__ = [
    "CurriculumPhase",
    "PAPER_PHASES",
    "RewardConfig",
    "REWARD_TERMS",
    "reward_terms",
    "curriculum_reward",
    "dock_v_tolerance",
]


@dataclass(frozen=True)
class CurriculumPhase:
    """Constants of one curriculum phase."""

    c1: float  # normalized |u| below which a stop earns the bonus (2·c1: no penalty)
    c2: float  # weight of the lateral terms c2·|u1| + c2·|u2|
    dock_reward: float  # R, the bonus for a stop with |u1|, |u2| < c1


PAPER_PHASES: tuple[CurriculumPhase, ...] = (
    CurriculumPhase(c1=0.05, c2=2.0, dock_reward=0.0),
    CurriculumPhase(c1=0.05, c2=5.0, dock_reward=150.0),
    CurriculumPhase(c1=0.02, c2=5.0, dock_reward=150.0),
    CurriculumPhase(c1=0.02, c2=10.0, dock_reward=150.0),
)

REWARD_TERMS = ("dock", "v1_tracking", "v2_tracking", "u1_centering", "u2_centering", "failure")


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the curriculum reward; the paper's values by default."""

    phases: tuple[CurriculumPhase, ...] = field(default=PAPER_PHASES)
    tracking_weight: float = 10.0  # the paper's 10 in 10·|v − v⁰|
    failure_penalty: float = (
        300.0  # ours (see module doc); exceeds the penalties of a slow approach
    )
    dock_v_tolerance: tuple[float, float] | None = None
    """ours, a training option: the bonus R also needs |v1 − v1⁰| and |v2 − v2⁰| below these
    (the readings' v of a mower at rest at most so far past the line; set from metres by
    `CurriculumConfig.dock_y_tolerance_m` through `dock_v_tolerance`); a stop beyond
    them in the 2·c1 band is worth 0. None: the paper's (Y past the line does not count)"""

    def phase(self, curriculum_phase: int) -> CurriculumPhase:
        """The constants of phase 1..len(phases); a clear error for anything else."""
        n = len(self.phases)
        if (
            isinstance(curriculum_phase, bool)
            or not isinstance(curriculum_phase, int | np.integer)
            or not 1 <= curriculum_phase <= n
        ):
            raise ValueError(
                f"curriculum_phase must be an integer in 1..{n}, got {curriculum_phase!r}"
            )
        return self.phases[int(curriculum_phase) - 1]


def dock_v_tolerance(geometry, dy_m: float) -> tuple[float, float]:
    """`RewardConfig.dock_v_tolerance` for a stop at most `dy_m` metres past the target:
    how far each marker's v reading moves, (|Δv1|, |Δv2|), when the mower stands that far past
    the target pose along Y (`geometry`: a `mowerlib.geometry.Geometry`)."""
    past = geometry.marker_centers(geometry.target_pose + np.array([0.0, float(dy_m), 0.0]))[0]
    return (abs(float(past[1]) - geometry.target_v[0]), abs(float(past[3]) - geometry.target_v[1]))


def reward_terms(
    reading: tuple,
    end_kind,
    phase: CurriculumPhase,
    target_v: tuple[float, float],
    config: RewardConfig,
    ops: SimpleNamespace = ARRAY,
) -> tuple[Any, dict[str, Any]]:
    """The reward and its named terms for the reading after a step, (u1, v1, u2, v2) as
    four arrays (any one shape, with `end_kind` of that shape) or with `ops=SCALAR` four
    floats; `end_kind` is how the step ended the episode (`EndKind`)."""
    u1, v1, u2, v2 = reading
    abs_u1, abs_u2 = abs(u1), abs(u2)
    docked = end_kind == EndKind.DOCKED
    worst_u = ops.maximum(abs_u1, abs_u2)
    bonus = docked & (worst_u < phase.c1)
    if config.dock_v_tolerance is not None:  # and at rest near enough the line (ours)
        tol1, tol2 = config.dock_v_tolerance
        bonus = bonus & (abs(v1 - target_v[0]) < tol1) & (abs(v2 - target_v[1]) < tol2)
    neutral = docked & (worst_u < 2 * phase.c1)  # includes `bonus`
    keep = 1.0 - neutral  # 1 where the penalty applies
    tracking = -config.tracking_weight * keep
    centering = -phase.c2 * keep
    dock = bonus * phase.dock_reward
    v1_tracking = abs(v1 - target_v[0]) * tracking
    v2_tracking = abs(v2 - target_v[1]) * tracking
    u1_centering = abs_u1 * centering
    u2_centering = abs_u2 * centering
    failure = (end_kind == EndKind.FAILED) * -config.failure_penalty
    reward = dock + v1_tracking + v2_tracking
    reward += u1_centering + u2_centering + failure
    terms = {"dock": dock, "v1_tracking": v1_tracking, "v2_tracking": v2_tracking,
             "u1_centering": u1_centering, "u2_centering": u2_centering, "failure": failure}
    return reward, terms


def curriculum_reward(
    readings: np.ndarray,
    end_kind: np.ndarray,
    phase: CurriculumPhase,
    target_v: tuple[float, float],
    config: RewardConfig,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """`reward_terms` for stored readings (N, 4) as (u1, v1, u2, v2) rows, end_kind (N,)
    (the replay buffer's relabelling)."""
    readings = np.asarray(readings, dtype=float)
    if readings.ndim != 2 or readings.shape[1] != READING_SIZE:
        raise ValueError(f"readings must have shape (N, {READING_SIZE}), got {readings.shape}")
    rows = np.ascontiguousarray(readings.T)  # (4, N): contiguous rows run faster
    return reward_terms(tuple(rows), np.asarray(end_kind), phase, target_v, config)
