"""The motors behind a small interface, and the simulated drive that plays them.

A real mower plugs in by implementing `MotorDriver` (two methods) for its motor controller;
the mower node never needs to know which drive it has.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from mowerlib.core.kinematics import CONTROL_PERIOD_S

if TYPE_CHECKING:  # the simulator is imported only where a virtual mower is built
    from mowerlib.reality import RealityConfig, SimulatedMower

__all__ = ["MotorDriver", "SimulatedDrive", "make_simulated_mower", "make_sim_plant", "DT_S"]

DT_S = CONTROL_PERIOD_S  # the control period (5 Hz), as in the in-process runner


@runtime_checkable
class MotorDriver(Protocol):
    """What the mower node drives. Both calls must return quickly (they run on the MQTT
    thread or the watchdog's)."""

    def set_velocity(self, v: float, omega: float) -> None:
        """Command forward speed v (m/s) and turn rate ω (rad/s, counter-clockwise)."""

    def stop(self) -> None:
        """Bring the motors to zero velocity (the fail-safe state)."""


def make_simulated_mower(
    pose: tuple[float, float, float], reality: RealityConfig | None, seed, dt: float = DT_S,
    limit: Callable[[float, float], tuple[float, float]] | None = None,
) -> SimulatedMower:
    """The virtual mower exactly as an in-process trial builds it:
    `SimulatedMower(pose, reality, dt, np.random.default_rng(seed))`.

    `seed` is anything `np.random.default_rng` takes that survives JSON: an int or a list of
    ints. An in-process run that wants the same trajectory must build its mower with this
    function (or the same expression) and the same seed. `limit` bounds what the mower
    executes (the node passes its `VelocityLimits.clamp_pair`); a limit that never bites, as
    the node's default one for the action table under the default reality, leaves the
    trajectory bit for bit the same. `reality=None` is the default level.
    """
    import numpy as np

    from mowerlib.reality import RealityConfig, SimulatedMower

    return SimulatedMower(tuple(float(p) for p in pose), reality or RealityConfig(), dt,
                          np.random.default_rng(seed), limit=limit)  # fmt: skip


def make_sim_plant(reset, dt: float = DT_S,
                   limit: Callable[[float, float], tuple[float, float]] | None = None):  # fmt: skip
    """The virtual mower a sim reset (`schema.SimReset`) asks for: the kinematic
    `make_simulated_mower`, or with a `world` the MuJoCo world's mower
    (`mowerlib.world.mujoco.remote.node_plant`; its physics has no command limit to apply,
    the node's validator bounds the commands). ValueError when the world is not one."""
    if reset.world is None:
        return make_simulated_mower(reset.pose, reset.reality, reset.seed, dt, limit=limit)
    from mowerlib.world.mujoco.remote import node_plant

    return node_plant(reset.world, reset.pose)


class SimulatedDrive:
    """`SimulatedMower` as a motor driver.

    - lockstep: each `set_velocity` is one `SimulatedMower.apply` (one 0.2 s step); `stop`
      is `SimulatedMower.stop()` (zero, and the commands in flight run out) — exactly what
      `run_closed_loop` does with the same calls.
    - realtime: `set_velocity` / `stop` only set the held command; `advance()`, called by
      the node's 5 Hz physics timer, applies it for one step.
    """

    def __init__(self, mower: SimulatedMower, lockstep: bool) -> None:
        self.mower = mower
        self.lockstep = lockstep
        self.command = (0.0, 0.0)

    def reset(self, mower: SimulatedMower) -> None:
        self.mower = mower
        self.command = (0.0, 0.0)

    def set_velocity(self, v: float, omega: float) -> None:
        self.command = (float(v), float(omega))
        if self.lockstep:
            self.mower.apply(v, omega)

    def stop(self) -> None:
        self.command = (0.0, 0.0)
        if self.lockstep:
            self.mower.stop()

    def advance(self) -> None:
        """Realtime: one physics step with the held command."""
        self.mower.apply(*self.command)

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.mower.pose

    @property
    def trajectory(self) -> list[tuple[float, float, float]]:
        return self.mower.trajectory

    @property
    def body(self) -> list[float] | None:
        """A MuJoCo mower's generalized positions now (None for the kinematic one)."""
        return getattr(self.mower, "body", None)
