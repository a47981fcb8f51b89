"""The closed loop: camera → detector → gate → fill missing → pose → predict past latency →
policy → slow zone → stop rule → (v, ω) → mower. See `loop` and `stages`.

`RenderedCamera` and `TruthReader` live in `mowerlib.sim.sensors` (simulation only); they
are still found here, loaded on first use, for callers written before they moved.
"""

from mowerlib.control.config import (
    MISSING_MARKER_MODES,
    SLOW_ZONE_MODES,
    STOP_RULES,
    ControlConfig,
    Decision,
)
from mowerlib.control.loop import (
    ControlLoop,
    LoopOutcome,
    Plant,
    Sensor,
    one_sensor,
    run_closed_loop,
)
from mowerlib.control.video import VideoCamera

__all__ = [
    "ControlConfig",
    "ControlLoop",
    "Decision",
    "LoopOutcome",
    "MISSING_MARKER_MODES",
    "Plant",
    "SLOW_ZONE_MODES",
    "STOP_RULES",
    "Sensor",
    "VideoCamera",
    "one_sensor",
    "run_closed_loop",
]

_MOVED_TO_SIM = {"RenderedCamera", "TruthReader"}


def __getattr__(name: str):
    if name in _MOVED_TO_SIM:
        from mowerlib.sim import sensors

        return getattr(sensors, name)
    raise AttributeError(f"module 'mowerlib.control' has no attribute {name!r}")
