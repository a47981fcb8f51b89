"""Robustness sweep: success rate and errors as each reality factor grows, per controller.

Each factor is one field of `RealityConfig` scaled from zero upward while the others stay at
the base level (`default`). The loop's own settings (its assumed latency among them) stay
fixed across a sweep, so the plots show what happens when the world drifts from what the
controller was built for. Readings are perfect apart from the swept reading noise and drops,
so a sweep takes seconds; the detector's own errors are measured in the 90-trial runs.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from mowerlib.control import ControlConfig
from mowerlib.evaluate import LoopSetup, run_protocol, success_rate, table1
from mowerlib.reality import REALITY_PRESETS, RealityConfig
from mowerlib.sim import DockingConfig

__all__ = ["FACTORS", "robustness_sweep"]

FACTORS: dict[str, dict[str, Any]] = {
    "reading noise": {"fields": {"reading_noise_px": 1.0}, "levels": [0, 0.5, 1, 2, 4],
                      "unit": "σ (px)"},
    "dropped detections": {"fields": {"drop_probability": 1.0}, "levels": [0, 0.1, 0.2, 0.4],
                           "unit": "probability per marker and frame"},
    "latency": {"fields": {"latency_steps": 1}, "levels": [0, 1, 2, 3],
                "unit": "control periods (0.2 s)"},
    "slip": {"fields": {"heading_rate_noise": 1.0}, "levels": [0, 0.05, 0.1, 0.2, 0.4],
             "unit": "heading-rate noise (relative)"},
    "camera mounting": {"fields": {"camera_lateral_error_m": 0.003, "camera_yaw_error_deg": 0.2},
                        "levels": [0, 1, 2, 4, 8], "unit": "× (3 mm, 0.2°)"},
}  # fmt: skip
"""Factor → the RealityConfig fields it scales (value per unit level), its levels, unit."""


def _reality_at(base: RealityConfig, fields: Mapping[str, float], level: float) -> RealityConfig:
    values = {}
    for name, per_unit in fields.items():
        value = per_unit * level
        values[name] = int(round(value)) if name == "latency_steps" else float(value)
    return dataclasses.replace(base, **values)


def robustness_sweep(
    controllers: Mapping[str, Any],
    docking: DockingConfig | None = None,
    factors: Mapping[str, Mapping[str, Any]] | None = None,
    base: RealityConfig | None = None,
    protocol: str = "random",
    n_trials: int = 50,
    seed: int = 0,
    levels: Mapping[str, Sequence[float]] | None = None,
    control: ControlConfig | None = None,
) -> dict[str, dict[str, Any]]:
    """For each factor and level, run `protocol` with every controller (a policy object with
    `act`) in the closed loop; returns factor → {levels, unit, controllers, name → [summary
    per level]}, each summary holding `success_rate` and `table1`."""
    docking = docking or DockingConfig()
    factors = factors or FACTORS
    base = base or REALITY_PRESETS["default"]
    control = control or ControlConfig(assumed_latency_steps=base.latency_steps)
    out: dict[str, dict[str, Any]] = {}
    # (controller, reality) → summary: a level that gives the base reality (the default's own
    # latency, slip and mounting, zero noise and drops) is the same trials under every factor
    # (each trial seeded by itself), so it runs once per controller
    ran: dict[tuple[str, RealityConfig], dict[str, Any]] = {}
    for factor, spec in factors.items():
        factor_levels = list((levels or {}).get(factor, spec["levels"]))
        entry: dict[str, Any] = {"levels": factor_levels, "unit": spec["unit"],
                                 "controllers": list(controllers)}  # fmt: skip
        for name, policy in controllers.items():
            summaries = []
            for level in factor_levels:
                reality = _reality_at(base, spec["fields"], level)
                if (name, reality) not in ran:
                    setup = LoopSetup(detector=None, reality=reality, control=control)
                    n = None if protocol == "paper90" else n_trials
                    results = run_protocol(policy, protocol, seed=seed, docking_config=docking,
                                           runner="loop", setup=setup, n_trials=n)  # fmt: skip
                    ran[name, reality] = {"success_rate": success_rate(results),
                                          "table1": table1(results)}  # fmt: skip
                summaries.append({"level": level, **copy.deepcopy(ran[name, reality])})
            entry[name] = summaries
        out[factor] = entry
    return out
