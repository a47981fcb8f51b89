"""The control loop's settings, grouped by the stage that reads them, and its decision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mowerlib.core import CONTROL_PERIOD_S, MAX_EPISODE_STEPS

__all__ = ["ControlConfig", "Decision", "STOP_RULES", "SLOW_ZONE_MODES", "MISSING_MARKER_MODES"]

STOP_RULES = ("predictive", "paper")
SLOW_ZONE_MODES = ("keep_steering", "best_slow", "keep_curvature")
MISSING_MARKER_MODES = ("predict", "hold")


@dataclass(frozen=True)
class ControlConfig:
    """How the loop decides; defaults are the evaluated ones. Fields by stage."""

    # stop rule (`StopRule`)
    stop_y_m: float = 1.0  # the stop line (the paper's: observed Y exceeds 1 m)
    stop_rule: str = "predictive"  # "predictive" or "paper" (see `StopRule`). Predictive, on
    # random starts (results/tuning/stop_rule_agents.json: the five multi-seed agents, seeds
    # 11–13 × 100, perfect readings, default reality): MAE Y 0.26 cm against 1.50 cm for the
    # paper's rule (max Y 0.62 against 2.10 cm), MAE θ 0.99° against 1.12°, both 100 % docked
    # prediction past the latency (`LatencyPrediction`)
    assumed_latency_steps: int = 1  # command latency the loop expects when predicting a stop
    # slow zone (`SlowZone`)
    slow_zone_m: float | None = 0.08  # within this of the line only the slowest speed; None:
    # one step at the fastest speed (its overshoot is what the slow zone avoids); 0 disables.
    # 0.08 m, on random starts (never the 90-trial grid): results/tuning/slow_zone_m.json
    # (benchmarks/tuning/loop.py, 3 × 100 starts, seeds 11–13, field detector, default
    # reality; means over seeds): MAE θ 0.698° against 0.831° for one fastest step (None,
    # and 0.04 m, the same trials) and 0.982° with none (0); 0.12 m is as good on θ (0.682°,
    # max 9.67° against 9.99°) and worse on X (0.411 against 0.399 cm): kept at 0.08.
    # Over the five agents of the multi-seed sweep (results/tuning/slow_zone_m_agents_field
    # .json, seeds 11–13 × 50 starts, field detector): 0.08 against 0, success 0.993 both,
    # MAE θ 1.19° against 0.96° (per agent 0.77/2.95/0.83/0.65/0.76 against
    # 1.11/1.14/0.86/0.70/0.97: seed 1's agent steers badly at the slowest speed), max θ
    # 8.75° against 8.82°. The rule fixed before that run (change only if 0 is no worse in
    # success, MAE θ and max θ) keeps 0.08; with perfect readings the same split
    # (results/tuning/slow_zone_m_agents.json: MAE θ 0.99° against 0.73°, 4 of 5 agents
    # better at 0.08)
    slow_zone_mode: str = "keep_curvature"  # the policy's action slowed along its own arc
    # (ω scaled by v_slowest / v); "keep_steering": its steering rate at the slowest speed
    # (which turns the mower up to 4× as much per metre); "best_slow": its best slowest
    # action. keep_curvature, on random starts (benchmarks/tuning/RULES.md's loop rule, fixed
    # before the runs; results/tuning/slow_zone_mode_agents_field.json: the five multi-seed
    # agents, seeds 11–13 × 50, field detector, default reality): MAE X 0.444 against 0.451
    # cm, MAE θ 0.909° against 1.194° for keep_steering (seed 1's agent 1.71° against
    # 2.95°), success 0.993 both; and checked together with max_missed_in_row 3
    # (max_missed_in_row_keep_curvature_{5,3}.json)
    # prediction past the latency, for the policy
    compensate_latency: bool = True  # feed the policy the readings predicted past the latency
    # fill missing (`MissingMarkers`)
    max_missed_in_row: int = 3  # frames with both markers missing before the loop stops the mower
    # On random starts (benchmarks/tuning/RULES.md's loop rule, fixed before the runs; the
    # five multi-seed agents, seeds 11–13 × 50, field detector, default reality): 3 frames
    # against 5, results/tuning/max_missed_in_row_agents.json: MAE X 0.438 against 0.451 cm,
    # MAE θ 1.107° against 1.194°, worst θ 11.2° against 25.0°, success 0.993 both; with
    # slow_zone_mode keep_curvature (max_missed_in_row_keep_curvature_{5,3}.json): MAE X
    # 0.431 against 0.444 cm, MAE θ 0.823° against 0.909°, success 0.993 both. (First, with
    # the committed agent alone, max_missed_in_row.json: max θ 5.03° at 3, 9.64° at 5, 21.0°
    # at 10.) A detection missing for longer than 0.6 s is a lost mower, not a noisy frame.
    # Its cost where detections drop out often (reported, not judged; perfect readings with
    # each marker dropped at random, the same agents and starts;
    # results/tuning/max_missed_in_row_drop{20,40}.json): 20 % dropped, 3 / 4 / 5 frames dock
    # 95.7 / 95.7 / 97.5 %; 40 % dropped, 61.1 / 72.8 / 79.9 %. A camera that loses the
    # markers that often wants a larger limit (`mowerlib dock --max-missed-in-row N`)
    max_one_missed_in_row: int = 15  # frames with one marker missing before it stops (3 s)
    # Measured (see `MissingMarkers`): the field detector lost a red stop button against a
    # red body for the last half metre of a trial, and five frames stopped the mower 23 cm
    # short. On random starts (results/tuning/max_one_missed_in_row_agents.json: the five
    # multi-seed agents, seeds 11–13 × 50, field detector, default reality; RULES.md's loop
    # rule) 5 frames gave the same trials as 15: kept
    missing_marker: str = "predict"  # a missing marker's reading: "predict" (moved) or "hold"
    # the run
    max_steps: int = MAX_EPISODE_STEPS  # 60 s at 5 Hz
    dt_s: float = CONTROL_PERIOD_S
    # gate (`ReadingGate`)
    gate_residual_px: float = 4.0  # a reading no rigid mower explains this well is a miss (0: off)
    # On random starts (results/tuning/gate_residual_px.json: seeds 11–13 × 50, field
    # detector, default reality, the committed agent): 2, 4 and 8 px the same trials (max θ
    # 9.64°, max X 2.80 cm, MAE θ 0.77°), off 11.91°, 3.40 cm, 0.81°: the detector's
    # outliers there are far off, so any of 2–8 px does; 4 px, the value it had, is kept
    gate_jump_m: float = 0.15  # a reading whose pose jumps further than this is a miss (0: off)
    gate_turn_deg: float = 15.0  # ... or turns further than this in one frame (0: off)
    # Both several times what the mower can do in a frame (0.2 m/s and 0.6 rad/s: 4 cm,
    # 7°). On random starts (results/tuning/gate_jump_m_agents.json, gate_turn_deg_agents
    # .json: the five multi-seed agents, seeds 11–13 × 50, field detector, default reality;
    # RULES.md's loop rule) either gate off gave the same trials as on: nothing there for them
    # to reject; kept as guards against outliers the validation starts do not show

    def __post_init__(self) -> None:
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
