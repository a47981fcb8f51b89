"""The reality model's actuation for N mowers in lockstep: a training option of the vector env.

`SimulatedMower` (mowerlib.reality) is the plant of the evaluation: one mower, floats. This is
the same model over arrays, so the curriculum can train with what separates the hardware
from the paper's simulator in the loop (`CurriculumConfig.train_reality`):

- the command sent `latency_steps` periods earlier is executed (zero before the first);
- a command below `deadband_m_s` does not move the mower;
- a gain error per episode, drawn for v and ω apart (uniform ± `gain_error`);
- per-step noise on v and ω (`velocity_noise`, `heading_rate_noise`, relative, Gaussian).

The model itself is `mowerlib.reality.executed_velocity`, which `SimulatedMower.apply`
uses too. The camera's mounting error (drawn once per evaluation run) and the image noise are
not modelled here: the first is a fixed offset the readings cannot reveal, the second belongs
to rendered frames.

`VectorDynamics` is the other training option (`CurriculumConfig.train_dynamics`): the drive
dynamics of `mowerlib.core.dynamics` between what the motors execute and the kinematic step,
fixed or drawn per mower and episode.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mowerlib.core.dynamics import DynamicsConfig, DynamicsRanges, apply_dynamics, initial_state
from mowerlib.core.kinematics import advance, arc_terms
from mowerlib.core.ops import ARRAY
from mowerlib.reality import RealityConfig, executed_velocity

__all__ = ["VectorActuation", "VectorDynamics"]


class VectorActuation:
    """What N mowers execute of the commands sent to them, as arc terms for `advance`."""

    def __init__(self, reality: RealityConfig, num_envs: int, dt: float) -> None:
        self.reality = reality
        self.dt = float(dt)
        n, k = int(num_envs), reality.latency_steps
        self.flight_v = np.zeros((k, n))  # commands in flight, oldest first
        self.flight_w = np.zeros((k, n))
        self.gain_v = np.ones(n)
        self.gain_w = np.ones(n)

    def restart(self, idx: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes for the mowers `idx`: nothing in flight, fresh gain errors."""
        r, k = self.reality, len(idx)
        self.flight_v[:, idx] = 0.0
        self.flight_w[:, idx] = 0.0
        if r.gain_error:
            self.gain_v[idx] = 1.0 + rng.uniform(-1, 1, k) * r.gain_error
            self.gain_w[idx] = 1.0 + rng.uniform(-1, 1, k) * r.gain_error

    def execute(
        self, v: np.ndarray, omega: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Send (v, ω) (N,) to every mower; the (chord, half turn, turn) each executes."""
        return arc_terms(*self.velocities(v, omega, rng), self.dt)

    def coast(self, idx: np.ndarray, x: np.ndarray, y: np.ndarray, th: np.ndarray,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """Where the mowers `idx`, at poses (x, y, th) (arrays of len(idx)), come to rest when
        a stop is sent now: each command still in flight executes, oldest first, through the
        same model (gain errors, noise, deadband)."""
        r, k = self.reality, len(idx)
        for j in range(r.latency_steps):
            z_v = rng.standard_normal(k) if r.velocity_noise else None
            z_w = rng.standard_normal(k) if r.heading_rate_noise else None
            v_cmd, w_cmd = self.flight_v[j, idx], self.flight_w[j, idx]
            v, w = executed_velocity(v_cmd, w_cmd, self.gain_v[idx], self.gain_w[idx], r, z_v,
                                     z_w, ARRAY)  # fmt: skip
            x, y, th = advance(x, y, th, *arc_terms(v, w, self.dt))
        return x, y, th

    def velocities(
        self, v: np.ndarray, omega: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Send (v, ω) (N,) to every mower; the (v m/s, ω rad/s) each motor executes (what
        the drive dynamics, if any, act on: `mowerlib.core.dynamics`)."""
        r = self.reality
        if r.latency_steps:
            v_cmd, w_cmd = self.flight_v[0].copy(), self.flight_w[0].copy()
            self.flight_v[:-1], self.flight_w[:-1] = self.flight_v[1:], self.flight_w[1:]
            self.flight_v[-1], self.flight_w[-1] = v, omega
        else:
            v_cmd, w_cmd = np.asarray(v, dtype=float), np.asarray(omega, dtype=float)
        n = len(self.gain_v)  # a noise that is off draws nothing
        z_v = rng.standard_normal(n) if r.velocity_noise else None
        z_w = rng.standard_normal(n) if r.heading_rate_noise else None
        return executed_velocity(v_cmd, w_cmd, self.gain_v, self.gain_w, r, z_v, z_w, ARRAY)


class VectorDynamics:
    """The drive dynamics of N mowers: a fixed `DynamicsConfig` (fields floats or arrays of
    N), or `DynamicsRanges` from which `restart` draws each mower's config anew
    (`DynamicsRanges.sample`); either way a new episode starts at rest."""

    def __init__(self, dynamics: DynamicsConfig | DynamicsRanges, num_envs: int) -> None:
        n = int(num_envs)
        self.dynamics = dynamics
        if isinstance(dynamics, DynamicsRanges):
            self.drawn = [f.name for f in dataclasses.fields(DynamicsRanges)]
            ideal = DynamicsConfig()
            # arrays of N, filled in place at each restart (no config built per episode)
            self.config = dataclasses.replace(ideal, **{
                name: np.full(n, float(getattr(ideal, name))) for name in self.drawn})  # fmt: skip
        elif isinstance(dynamics, DynamicsConfig):
            self.drawn = []
            for f in dataclasses.fields(dynamics):
                value = getattr(dynamics, f.name)
                if np.ndim(value) and np.shape(value) != (n,):
                    raise ValueError(f"dynamics.{f.name} must be a float or an array of "
                                     f"num_envs={n}, got shape {np.shape(value)}")  # fmt: skip
            self.config = dynamics
        else:
            raise ValueError(f"dynamics must be a DynamicsConfig, DynamicsRanges or None, got "
                             f"{dynamics!r}")  # fmt: skip
        self.state = initial_state(n)

    def restart(self, idx: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes for the mowers `idx`: at rest, and (ranges) a config drawn each."""
        self.state.v[idx] = 0.0
        self.state.w[idx] = 0.0
        if self.drawn:
            drawn = self.dynamics.sample(rng, len(idx))
            for name in self.drawn:
                getattr(self.config, name)[idx] = getattr(drawn, name)

    def arc(self, v: np.ndarray, omega: np.ndarray, dt: float):
        """The (chord, half turn, turn) of each mower's body for the motors' (v, ω) (N,)."""
        v_body, w_body, self.state = apply_dynamics(self.state, v, omega, dt, self.config)
        return arc_terms(v_body, w_body, dt)
