"""The docking task's step, once: readings from the markers' boxes, how a step ends the
episode, and the constants every part shares.

Written against an `ops` namespace (`mowerlib.core.ops`), so the vector env evaluates it on
(N,) arrays and the single env on floats (its N = 1 case without numpy's per-call cost).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

from mowerlib.core.ops import ARRAY

__all__ = [
    "READING_SIZE",
    "HISTORY_LENGTH",
    "OBSERVATION_SIZE",
    "MAX_EPISODE_STEPS",
    "SUCCESS_X_M",
    "SUCCESS_THETA_DEG",
    "FAILURES",
    "EndKind",
    "readings_from_boxes",
    "step_end",
    "CurriculumPhaseMixin",
]

READING_SIZE = 4  # (u1, v1, u2, v2): the two markers' normalized box centers
HISTORY_LENGTH = 3  # readings in one observation, oldest first
OBSERVATION_SIZE = HISTORY_LENGTH * READING_SIZE
MAX_EPISODE_STEPS = 300  # control periods (60 s at 5 Hz): twice the slowest straight approach
SUCCESS_X_M = 0.04  # the paper's success at the stop: |X| < 4 cm ...
SUCCESS_THETA_DEG = 7.0  # ... and |θ| < 7°
SUCCESS_THETA_RAD = math.radians(SUCCESS_THETA_DEG)
FAILURES = ("marker_out_of_view", "left_workspace_x", "left_workspace_y", "turned_away")


class EndKind:
    """How a step ended the episode; stored with each transition for relabelling."""

    RUNNING = 0  # not ended (a time-limit truncation also stores RUNNING: it is not an outcome)
    DOCKED = 1  # Y ≥ 1 m
    FAILED = 2  # a marker left the image or the mower left the workspace


def readings_from_boxes(boxes, ops: SimpleNamespace = ARRAY) -> tuple[tuple, Any]:
    """The reading (u1, v1, u2, v2), each clipped to [−1, 1], and whether both markers'
    boxes lie inside the image, from `boxes[k][m]`: k = u_min, v_min, u_max, v_max and m =
    marker. Arrays: the layout of `Geometry.marker_boxes_planar` (entries (N,)), reading
    (4, N); floats: that of `Geometry.marker_boxes_one`, reading a tuple."""
    (umin1, umin2), (vmin1, vmin2), (umax1, umax2), (vmax1, vmax2) = boxes
    in_view = (ops.min4(umin1, umin2, vmin1, vmin2) >= -1.0) & (
        ops.max4(umax1, umax2, vmax1, vmax2) <= 1.0
    )
    return ops.box_centers(boxes), in_view


def step_end(x, y, theta, in_view, config, target_y: float, ops: SimpleNamespace = ARRAY):
    """How a step to pose (x, y, θ) ends the episode: (`EndKind`, failures by name).

    Docked when Y ≥ the target Y; otherwise failed when any named failure holds (a marker
    out of the image, |X| out of `config.workspace_x_m`, Y below `config.workspace_y_min_m`,
    |θ| above `config.max_heading_rad`). `config` is a `DockingConfig`.
    """
    docked = y >= target_y
    x_low, x_high = config.workspace_x_m
    out_of_view = ops.logical_not(in_view)
    off_x = (x < x_low) | (x > x_high)
    off_y = y < config.workspace_y_min_m
    turned = abs(theta) > config.max_heading_rad
    failed = (out_of_view | off_x | off_y | turned) & (y < target_y)
    failures = {"marker_out_of_view": out_of_view, "left_workspace_x": off_x,
                "left_workspace_y": off_y, "turned_away": turned}  # fmt: skip
    return docked * EndKind.DOCKED + failed * EndKind.FAILED, failures


class CurriculumPhaseMixin:
    """The curriculum phase of a docking env (single or vector) and its reset options."""

    config: Any  # a DockingConfig

    @property
    def curriculum_phase(self) -> int:
        return self._curriculum_phase

    @curriculum_phase.setter
    def curriculum_phase(self, phase: int) -> None:
        self._phase_params = self.config.reward.phase(phase)
        self._curriculum_phase = int(phase)

    def _apply_reset_options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """Check the reset options (`pose`, `phase`), set the phase; return the options."""
        options = options or {}
        unknown = set(options) - {"pose", "phase"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: 'pose', 'phase'")
        if "phase" in options:
            self.curriculum_phase = options["phase"]
        return options
