"""What the tuning studies share: the validation seeds and one agent through one loop on
their random starts (imported by `loop.py` and `agents.py`, which run as scripts)."""

from __future__ import annotations

import numpy as np

from mowerlib.control import ControlConfig
from mowerlib.evaluate import LoopSetup, run_protocol, success_rate, table1
from mowerlib.reality import REALITY_PRESETS

VALIDATION_SEEDS = (11, 12, 13)  # the tuning seeds: not the run seeds of the reported tables
REALITY = REALITY_PRESETS["default"]


def on_validation_starts(policy, control: ControlConfig, detector, seeds, n: int,
                         protocol: str = "random", reality=REALITY,
                         dynamics=None) -> list[dict]:  # fmt: skip
    """Per seed: `n` starts of `protocol` through the closed loop under `reality` (the
    default reality model unless a study names another), `detector` (a loaded
    `MarkerDetector`) or perfect readings (None): the success rate, Table I and the mean
    signed final heading (a bias the absolute errors hide). `dynamics`: the kinematic plant's
    drive dynamics (`LoopSetup.dynamics`; ranges are drawn per trial), None: none."""
    setup = LoopSetup(detector=detector, style="field", reality=reality, control=control,
                      dynamics=dynamics)  # fmt: skip
    figures = []
    for seed in seeds:
        results = run_protocol(policy, protocol, seed=seed, runner="loop",
                               docking_config=policy.docking_config, setup=setup,
                               n_trials=n)  # fmt: skip
        theta = float(np.mean([r.final_theta_deg for r in results]))
        figures.append({"seed": seed, "success_rate": success_rate(results),
                        "table1": table1(results), "mean_theta_deg": theta})  # fmt: skip
    return figures
