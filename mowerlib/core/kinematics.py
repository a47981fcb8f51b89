"""Unicycle kinematics of the mower, integrated exactly over one control period.

Ẋ = −v·sin θ, Ẏ = v·cos θ, θ̇ = ω with (v, ω) held constant for dt: the rear axle moves on a
circular arc (a straight line when ω = 0). Written with sinc so that ω → 0 needs no branch:

    X' = X − v·dt·sin(θ + ω·dt/2)·sinc(ω·dt/2)
    Y' = Y + v·dt·cos(θ + ω·dt/2)·sinc(ω·dt/2)
    θ' = θ + ω·dt
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CONTROL_PERIOD_S", "step_unicycle", "step_unicycle_one"]

CONTROL_PERIOD_S = 0.2  # s, the paper's 5 Hz command rate


def step_unicycle(
    x: np.ndarray, y: np.ndarray, theta: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact arc step for arrays of poses (m, m, rad) and commands (m/s, rad/s)."""
    half = omega * (dt / 2)
    chord = v * dt * np.sinc(half / np.pi)  # np.sinc(x) = sin(πx)/(πx)
    mid = theta + half
    return x - chord * np.sin(mid), y + chord * np.cos(mid), theta + omega * dt


def step_unicycle_one(
    x: float, y: float, theta: float, v: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """The same step for one pose, in pure Python (the single env's fast path)."""
    half = omega * dt / 2
    sinc = math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6
    chord = v * dt * sinc
    mid = theta + half
    return x - chord * math.sin(mid), y + chord * math.cos(mid), theta + omega * dt
