"""One episode of the single env under a fixed action or a policy, with everything it saw."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mowerlib.core import EndKind
from mowerlib.sim.env import MowerDockingEnv

__all__ = ["Rollout", "rollout"]


@dataclass
class Rollout:
    """An episode (or its first `max_steps` steps): per-step rewards and named reward terms,
    the true poses from the start, and how it ended."""

    rewards: list[float] = field(default_factory=list)
    terms: list[dict[str, float]] = field(default_factory=list)
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)
    end_kind: int = EndKind.RUNNING
    info: dict[str, Any] = field(default_factory=dict)  # of the last step

    @property
    def steps(self) -> int:
        return len(self.rewards)

    @property
    def total(self) -> float:
        return float(sum(self.rewards))

    @property
    def docked(self) -> bool:
        return self.end_kind == EndKind.DOCKED


def rollout(
    env: MowerDockingEnv,
    action: int | Callable[[np.ndarray], int],
    pose: tuple[float, float, float] | None = None,
    phase: int | None = None,
    max_steps: int | None = None,
    seed: int | None = None,
) -> Rollout:
    """Reset `env` (at `pose` (x m, y m, θ deg) and `phase` when given) and step it with
    `action` (an index, or a policy observation → index) until the episode ends or
    `max_steps` steps have run."""
    options = {k: v for k, v in (("pose", pose), ("phase", phase)) if v is not None}
    obs, _ = env.reset(seed=seed, options=options)
    run = Rollout()
    while max_steps is None or run.steps < max_steps:
        obs, reward, terminated, truncated, run.info = env.step(
            action(obs) if callable(action) else action
        )
        run.rewards.append(float(reward))
        run.terms.append(run.info["reward_terms"])
        if terminated or truncated:
            run.end_kind = run.info["end_kind"]
            break
    run.trajectory = list(env.trajectory)
    return run
