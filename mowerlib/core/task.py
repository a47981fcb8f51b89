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
    "COMMAND_SIZE",
    "observation_size",
    "observation_commands_of",
    "mirror_signs",
    "command_scale",
    "normalized_commands",
    "policy_commands",
    "newest_reading",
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
OBSERVATION_SIZE = HISTORY_LENGTH * READING_SIZE  # the paper's observation: readings only
COMMAND_SIZE = 2  # (v, ω) of one command sent, each over the action table's largest |v|, |ω|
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


# ---------------------------------------------------------------------- the observation
# The paper's observation is the last three readings, oldest first (12 numbers). A
# command-aware observation (`CurriculumConfig.observation_commands` = k) appends the last k
# commands sent, oldest first, each (v / max|v|, ω / max|ω|) over the action table: with
# latency the command in flight is part of the state, and three readings do not show it.
# Zeros before the first command of an episode (the mower at rest).


def observation_size(commands: int = 0) -> int:
    """Numbers in one observation with the last `commands` commands beside the readings."""
    if not isinstance(commands, int) or isinstance(commands, bool) or commands < 0:
        raise ValueError(f"observation_commands must be an integer ≥ 0, got {commands!r}")
    return OBSERVATION_SIZE + COMMAND_SIZE * commands


def observation_commands_of(size: int) -> int:
    """The number of commands in an observation of `size` numbers (the inverse of
    `observation_size`); a size no such observation has is an error naming the sizes."""
    extra = int(size) - OBSERVATION_SIZE
    if extra < 0 or extra % COMMAND_SIZE:
        raise ValueError(
            f"an observation has {OBSERVATION_SIZE} + {COMMAND_SIZE}·k numbers (three readings, "
            f"then k commands), got {size}"
        )
    return extra // COMMAND_SIZE


def mirror_signs(commands: int = 0) -> tuple[float, ...]:
    """Each observation number's sign in the task's left–right mirror image: u1, u2 of every
    reading and ω of every command negate; v1, v2 and v stay."""
    readings = (-1.0, 1.0, -1.0, 1.0) * HISTORY_LENGTH
    return readings + (1.0, -1.0) * commands


def newest_reading(obs):
    """The newest reading (…, 4) of observations (…, 12 + 2k): the numbers just before the
    commands (the last four when there are none)."""
    return obs[..., OBSERVATION_SIZE - READING_SIZE : OBSERVATION_SIZE]


def command_scale(action_table) -> tuple[float, float]:
    """(max |v|, max |ω|) over an action table of (v, ω) rows: what a command's numbers are
    divided by, in the observation and the network's action head (1 where a column is all 0)."""
    v = max(abs(float(row[0])) for row in action_table)
    w = max(abs(float(row[1])) for row in action_table)
    return (v or 1.0, w or 1.0)


def normalized_commands(action_table):
    """The action table (A, 2) as the observation and the network's action head hold it:
    each row (v / max|v|, ω / max|ω|) over the table (`command_scale`), float64."""
    import numpy as np

    table = np.asarray(action_table, dtype=float)
    return table / np.array(command_scale(table))


def policy_commands(policy) -> int:
    """The commands beside the readings a policy takes (`Policy.observation_commands`; of a
    bound method's object, e.g. `policy.act`), 0 for the paper's observation."""
    owner = getattr(policy, "__self__", policy)
    return int(getattr(owner, "observation_commands", 0))
