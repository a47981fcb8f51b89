"""A classical baseline: a proportional visual-servo controller on the same four readings.

Image-based visual servoing on the two marker centers, quantized to the same action table
the agent uses:

    ω = −k_lateral · (u1 + u2)/2 − k_heading · (u1 − u2)

The mean horizontal position of the markers measures the lateral offset (the camera looks
toward −Y, so a mower at +X reads u < 0 and must turn counter-clockwise, ω > 0, to come
back); their difference measures the heading (θ > 0 puts the front marker further right).
The front marker already leads the mean when the mower turns, so the tuned heading gain comes
out small and negative: it shifts weight toward the rear marker, damping the pursuit.
The speed is chosen from how far the front marker is from its target height v1⁰ (a proxy for
the distance to go): fast far away, slow near the line.

The gains are tuned on random starts from the paper's distribution and a wider one —
never on the 90-trial grid — by `tune_p_controller`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from mowerlib.geometry import Geometry
from mowerlib.sim import DockingConfig, EndKind, MowerDockingVectorEnv

__all__ = ["PControllerConfig", "PController", "tune_p_controller"]


@dataclass(frozen=True)
class PControllerConfig:
    # tuned by tune_p_controller(n_starts=1000, seed=0) over k_lateral ∈ {4..24} and
    # k_heading ∈ {−10..2}: 100 % success, MAE X 0.11 cm and θ 0.40° on those random starts
    k_lateral: float = 10.0  # rad/s per unit of mean u
    k_heading: float = -2.0  # rad/s per unit of u1 − u2
    fast_above: float = 0.5  # v1⁰ − v1 above this: the fastest speed
    medium_above: float = 0.2  # above this: the middle speed; below: the slowest


class PController:
    """obs (12,) or (B, 12) → action index into the action table (nearest (v, ω))."""

    def __init__(
        self, actions, config: PControllerConfig | None = None, geometry: Geometry | None = None
    ) -> None:
        self.actions = np.asarray(actions, dtype=float)
        self.config = config or PControllerConfig()
        self.geometry = geometry or Geometry()
        self.v1_target = float(self.geometry.target_readings[1])
        self.speeds = np.unique(self.actions[:, 0])
        self.n_actions = len(self.actions)

    def command(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The continuous command (v, ω) before quantization, for (B, 12) observations."""
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        u1, v1, u2 = obs[:, 8], obs[:, 9], obs[:, 10]  # the newest reading
        c = self.config
        omega = -c.k_lateral * (u1 + u2) / 2 - c.k_heading * (u1 - u2)
        to_go = self.v1_target - v1
        lo, mid, hi = self.speeds[0], self.speeds[len(self.speeds) // 2], self.speeds[-1]
        v = np.where(to_go > c.fast_above, hi, np.where(to_go > c.medium_above, mid, lo))
        return v, omega

    def act(self, obs: np.ndarray) -> int | np.ndarray:
        single = np.asarray(obs).ndim == 1
        v, omega = self.command(obs)
        # nearest action: exact speed, then nearest steering rate
        cost = np.abs(self.actions[None, :, 0] - v[:, None]) * 1e3 + np.abs(
            self.actions[None, :, 1] - omega[:, None]
        )  # (B, A)
        action = cost.argmin(axis=1)
        return int(action[0]) if single else action


def _score(controller: PController, config: DockingConfig, starts: np.ndarray) -> dict:
    """Run every start (N, 3 as m, m, deg) once in the vector env; docking errors and failures."""
    env = MowerDockingVectorEnv(num_envs=len(starts), config=config)
    obs, _ = env.reset(seed=0, options={"pose": starts})
    done = np.zeros(len(starts), bool)
    final = np.full((len(starts), 3), np.nan)
    ended_as = np.zeros(len(starts), int)
    for _ in range(env.max_episode_steps):
        obs, _, term, trunc, info = env.step(controller.act(obs))
        new = (term | trunc) & ~done
        if new.any():
            final[new] = info["final_pose"][new]
            ended_as[new] = np.where(trunc[new], -1, info["end_kind"][new])
            done |= new
        if done.all():
            break
    docked = ended_as == EndKind.DOCKED
    x_cm = np.abs(final[:, 0]) * 100
    th_deg = np.degrees(np.abs(final[:, 2]))
    success = docked & (x_cm < 4) & (th_deg < 7)
    return {
        "success_rate": float(success.mean()),
        "mae_x_cm": float(np.nanmean(np.where(docked, x_cm, np.nan))) if docked.any() else math.inf,
        "mae_theta_deg": float(np.nanmean(np.where(docked, th_deg, np.nan)))
        if docked.any()
        else math.inf,
    }


def tune_p_controller(
    n_starts: int = 400,
    seed: int = 0,
    config: DockingConfig | None = None,
    k_lateral: tuple[float, ...] = (1.0, 2.0, 4.0, 6.0, 8.0),
    k_heading: tuple[float, ...] = (2.0, 4.0, 6.0, 10.0, 15.0),
) -> tuple[PControllerConfig, list[dict]]:
    """Grid-search the gains on random starts (the paper's distribution for half, a wider one
    — |X| ≤ 0.3 m, |θ| ≤ 40° — for the other half); never the 90-trial grid. The score is the
    success rate, then MAE X (cm) + MAE θ (deg)."""
    config = config or DockingConfig()
    rng = np.random.default_rng(seed)
    half = n_starts // 2
    starts = np.concatenate([
        rng.uniform([-0.2, -0.2, -30], [0.2, 0.2, 30], size=(half, 3)),
        rng.uniform([-0.3, -0.2, -40], [0.3, 0.2, 40], size=(n_starts - half, 3)),
    ])  # fmt: skip
    geometry = Geometry(config.geometry)
    starts = starts[
        geometry.markers_in_view(np.column_stack([starts[:, :2], np.radians(starts[:, 2])]))
    ]
    results = []
    for kl, kh in itertools.product(k_lateral, k_heading):
        cfg = dataclasses.replace(PControllerConfig(), k_lateral=kl, k_heading=kh)
        score = _score(PController(config.actions, cfg, geometry), config, starts)
        results.append({"k_lateral": kl, "k_heading": kh, **score})
    best = max(results, key=lambda r: (r["success_rate"], -(r["mae_x_cm"] + r["mae_theta_deg"])))
    return dataclasses.replace(PControllerConfig(), k_lateral=best["k_lateral"],
                               k_heading=best["k_heading"]), results  # fmt: skip
