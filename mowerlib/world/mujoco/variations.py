"""Physics the agents never saw: named variations of the MuJoCo mower and its lawn.

Each is a set of `MujocoWorldConfig` fields changed from the nominal world; a suite runs
every agent once per variation (`sweeps/mujoco_variations.yaml`). The values are this
project's, chosen from what a lawn and a mower of the paper's size plausibly do, never from
docking trials:

- `low_friction`: tyre friction 0.5 (nominal 1.0): wet or short-cut grass, the lower end of
  rubber on grass;
- `heavy`: chassis 25.5 kg (nominal 17 kg, +50 %; the body's inertia grows with it): a
  larger battery, a full collector;
- `slope`: the lawn tilted 5° (9 %), falling towards +X (across the docking direction);
- `bumps`: smooth bumps of 2 cm peak height (nominal flat; the committed evaluation's bumps
  are 1 cm);
- `wheel_asymmetry`: the left tyre 3 % larger in radius than the right (a worn or soft tyre),
  the software still assuming equal ones;
- `motor_lag`: each wheel's speed set-point through a 0.15 s first-order lag (a driver's
  ramp).
"""

from __future__ import annotations

import dataclasses

from mowerlib.world.mujoco.config import MujocoWorldConfig

__all__ = ["VARIATIONS", "variation_world"]

VARIATIONS: dict[str, dict] = {
    "low_friction": {"tyre_friction": 0.5},
    "heavy": {"chassis_mass_kg": 25.5},
    "slope": {"slope_deg": 5.0, "slope_azimuth_deg": 0.0},
    "bumps": {"bumps_amplitude_m": 0.02},
    "wheel_asymmetry": {"wheel_radius_asymmetry": 0.03},
    "motor_lag": {"motor_lag_s": 0.15},
}
"""Variation name → the `MujocoWorldConfig` fields it changes."""


def variation_world(name: str | None, world: MujocoWorldConfig | None = None) -> MujocoWorldConfig:
    """`world` (default the nominal one) with the variation `name`'s fields; None or
    "nominal": unchanged. A clear error for an unknown name."""
    world = world or MujocoWorldConfig()
    if name in (None, "nominal"):
        return world
    if name not in VARIATIONS:
        raise ValueError(f"unknown MuJoCo variation {name!r}; known: nominal, "
                         f"{', '.join(sorted(VARIATIONS))}")  # fmt: skip
    return dataclasses.replace(world, **VARIATIONS[name])
