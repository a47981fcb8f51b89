"""The control loop's settings, grouped by the stage that reads them, and its decision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mowerlib.core import COMMAND_LATENCY_STEPS, CONTROL_PERIOD_S, MAX_EPISODE_STEPS
from mowerlib.geometry import STOP_LINE_Y_M

__all__ = ["ControlConfig", "Decision", "STOP_RULES", "SLOW_ZONE_MODES", "MISSING_MARKER_MODES"]

STOP_RULES = ("predictive", "paper")
SLOW_ZONE_MODES = ("keep_steering", "best_slow", "keep_curvature")
MISSING_MARKER_MODES = ("predict", "hold")


@dataclass(frozen=True)
class ControlConfig:
    """How the loop decides; defaults are the evaluated ones, fields by stage. Each tuned
    default's record and rule: benchmarks/tuning/RECORDS.md."""

    # stop rule (`StopRule`)
    stop_y_m: float = STOP_LINE_Y_M  # m, the stop line (the paper's: observed Y exceeds 1 m)
    stop_rule: str = "predictive"  # "predictive" or "paper" (see `StopRule`); predictive:
    # MAE Y 0.26 against 1.50 cm, results/tuning/stop_rule_agents.json
    # prediction past the latency (`LatencyPrediction`)
    assumed_latency_steps: int = COMMAND_LATENCY_STEPS  # periods of command latency expected
    # slow zone (`SlowZone`)
    slow_zone_m: float | None = 0.08  # m before the line where only the slowest speed runs;
    # None: one step at the fastest speed; 0: off. 0.08 by the loop rule of
    # benchmarks/tuning/RULES.md, results/tuning/slow_zone_m_agents_field.json
    slow_zone_mode: str = "keep_curvature"  # the policy's action slowed along its own arc (ω
    # scaled by v_slowest / v); "keep_steering": its ω at the slowest speed; "best_slow": its
    # best slowest action. By the loop rule, results/tuning/slow_zone_mode_agents_field.json
    compensate_latency: bool = True  # feed the policy the readings predicted past the latency
    # fill missing (`MissingMarkers`)
    max_missed_in_row: int = 3  # frames with both markers missing before the loop stops (0.6
    # s); by the loop rule, results/tuning/max_missed_in_row_keep_curvature_3.json. A camera
    # that drops detections often wants more (`mowerlib dock --max-missed-in-row N`;
    # results/tuning/max_missed_in_row_drop40.json)
    max_one_missed_in_row: int = 15  # frames with one marker missing before it stops (3 s);
    # 5 gave the same trials, results/tuning/max_one_missed_in_row_agents.json
    missing_marker: str = "predict"  # a missing marker's reading: "predict" (moved) or "hold"
    # the run
    max_steps: int = MAX_EPISODE_STEPS  # periods, 60 s at 5 Hz
    dt_s: float = CONTROL_PERIOD_S  # s, the control period
    # gate (`ReadingGate`)
    gate_residual_px: float = 4.0  # px: a reading no rigid mower explains this well is a miss
    # (0: off); 2–8 px the same trials, results/tuning/gate_residual_px.json
    gate_jump_m: float = 0.15  # m: a reading whose pose jumps further is a miss (0: off)
    gate_turn_deg: float = 15.0  # deg: ... or turns further than this in one frame (0: off)
    # both several times a frame's motion (4 cm, 7°); off gave the same trials,
    # results/tuning/gate_jump_m_agents.json, results/tuning/gate_turn_deg_agents.json
    gate_reacquire_frames: int = 3  # this many readings in a row that the jump or turn gate
    # refused, each explained by a rigid mower and each within the gates of the one before,
    # replace the reference: it was the wrong one (a false detection taken first, at dusk),
    # not they. 0: never. Not tuned: the loss limit (max_missed_in_row), so a wrong reference
    # cannot turn correct readings into a loss of the markers

    def __post_init__(self) -> None:
        if not isinstance(self.gate_reacquire_frames, int) or self.gate_reacquire_frames < 0:
            raise ValueError(f"gate_reacquire_frames must be an integer ≥ 0 (0: never), got "
                             f"{self.gate_reacquire_frames!r}")  # fmt: skip
        if self.stop_rule not in STOP_RULES:
            raise ValueError(f"stop_rule must be one of {STOP_RULES}, got {self.stop_rule!r}")
        if self.slow_zone_mode not in SLOW_ZONE_MODES:
            raise ValueError(
                f"slow_zone_mode must be one of {SLOW_ZONE_MODES}, got {self.slow_zone_mode!r}"
            )
        if self.max_missed_in_row < 1:
            raise ValueError(f"max_missed_in_row must be ≥ 1, got {self.max_missed_in_row}")
        if self.max_one_missed_in_row < self.max_missed_in_row:
            raise ValueError(
                f"max_one_missed_in_row ({self.max_one_missed_in_row}) must be ≥ "
                f"max_missed_in_row ({self.max_missed_in_row}): one marker seen is better "
                "than none"
            )
        if self.missing_marker not in MISSING_MARKER_MODES:
            raise ValueError(
                f"missing_marker must be 'predict' or 'hold', got {self.missing_marker!r}"
            )

    @classmethod
    def plain(cls, **changes) -> ControlConfig:
        """The paper's loop: stop when the observed Y reaches the line, no slow zone, the
        policy fed the readings as they come (no latency compensation), no gate on
        implausible readings, a missing marker held at its last reading; `changes` on top."""
        fields = dict(stop_rule="paper", assumed_latency_steps=0, slow_zone_m=0.0,
                      compensate_latency=False, gate_residual_px=0.0, gate_jump_m=0.0,
                      gate_turn_deg=0.0, missing_marker="hold")  # fmt: skip
        return cls(**{**fields, **changes})


@dataclass
class Decision:
    """What the loop decided for one frame."""

    v: float
    omega: float
    action: int | None  # the policy's action (index into the table); None for a stop or a
    # wait. In the slow zone (v, ω) is that action slowed, and with "keep_curvature" a command
    # outside the table
    stop: bool
    reason: str  # "", "observed_y", "markers_lost", "max_steps", "waiting_for_markers"
    readings: np.ndarray  # the (held) reading used, (4,)
    observed_pose: np.ndarray  # (3,) X m, Y m, θ rad estimated from the readings
    missed: int  # markers missing in this frame (0..2)
