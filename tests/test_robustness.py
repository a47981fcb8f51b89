"""The robustness sweep (notebook 03's section): each factor scaled from zero while the
others stay at the default reality; a level that gives the default reality itself is the
same trials under every factor, so it runs once per controller."""

import dataclasses

from mowerlib import robustness
from mowerlib.baselines import PController, PControllerConfig
from mowerlib.control import ControlConfig
from mowerlib.evaluate import LoopSetup, run_protocol, table1
from mowerlib.reality import REALITY_PRESETS
from mowerlib.sim import DockingConfig

DEFAULT = REALITY_PRESETS["default"]


def test_the_base_reality_runs_once_per_controller_and_is_what_a_fresh_run_gives(monkeypatch):
    docking = DockingConfig()
    controllers = {"P": PController(docking.action_array),
                   "P soft": PController(docking.action_array,
                                         PControllerConfig(k_lateral=6.0))}  # fmt: skip
    # noise 0, drops 0, latency 1 and slip 0.05 are the default reality: 4 levels, one run
    levels = {"reading noise": [0, 2], "dropped detections": [0, 0.2], "latency": [1, 2],
              "slip": [0.05, 0.2]}  # fmt: skip
    factors = {k: robustness.FACTORS[k] for k in levels}
    calls = []

    def counted(policy, protocol, **kwargs):
        calls.append(kwargs["setup"].reality)
        return run_protocol(policy, protocol, **kwargs)

    monkeypatch.setattr(robustness, "run_protocol", counted)
    sweep = robustness.robustness_sweep(controllers, docking, factors, n_trials=6,
                                        levels=levels)  # fmt: skip
    assert len(calls) == 2 * (1 + 4)  # per controller: the base once, each other level once
    assert calls.count(DEFAULT) == 2
    for name, policy in controllers.items():
        at_base = [s for f, lv in levels.items() for s in sweep[f][name] if s["level"] == lv[0]]
        assert [s["level"] for s in at_base] == [0, 0, 1, 0.05]
        fresh = run_protocol(policy, "random", seed=0, docking_config=docking, runner="loop",
                             setup=LoopSetup(detector=None, reality=DEFAULT,
                                             control=ControlConfig(assumed_latency_steps=1)),
                             n_trials=6)  # fmt: skip
        assert all(s["table1"] == table1(fresh) for s in at_base)
        assert sweep["reading noise"][name][1]["table1"] != table1(fresh)  # not all the same
    # a summary is the sweep's own: changing one level's does not change another's
    sweep["slip"]["P"][0]["table1"]["mae"]["x_cm"] = -1.0
    assert sweep["latency"]["P"][0]["table1"]["mae"]["x_cm"] != -1.0
    assert dataclasses.replace(DEFAULT) == DEFAULT  # the cache key: equal configs, equal keys
