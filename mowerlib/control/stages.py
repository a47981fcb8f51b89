"""The control loop's stages, each a small object with its own `ControlConfig` fields.

    readings ─gate─▶ fill missing ─▶ pose (least squares) ─▶ predict past latency
             ─▶ policy (on the predicted readings) ─▶ slow zone ─▶ stop rule ─▶ (v, ω)

- `ReadingGate` (`gate_residual_px`, `gate_jump_m`, `gate_turn_deg`): a complete reading
  that no rigid mower explains (least-squares residual, e.g. a red flower taken for the stop
  button), or whose pose jumps or turns further than the mower can in one frame, is a miss.
- `MissingMarkers` (`missing_marker`, `max_missed_in_row`, `max_one_missed_in_row`): a missed
  marker holds its last reading, or with "predict" is put where the last pose carried through
  the command executed since says it is; too many misses in a row stop the mower. The longer
  limit for one marker is measured: a red body around the red stop button made the field
  detector lose the button for the last half metre of a trial, and five frames stopped the
  mower 23 cm short.
- `LatencyPrediction` (`assumed_latency_steps`, `compensate_latency`, `dt_s`): the commands
  in flight; where the mower comes to rest if stopped now, and (a Smith predictor) the
  readings the policy should act on, so a policy trained without delay sees the world as in
  training.
- `SlowZone` (`slow_zone_m`, `slow_zone_mode`): near the line only the slowest speed, with
  the policy's steering rate ("keep_steering"), its best slowest action ("best_slow"), or
  the steering rate scaled with the speed, so the mower follows the arc the policy chose
  ("keep_curvature"; a command outside the action table).
- `StopRule` (`stop_y_m`, `stop_rule`): "paper" stops at the first observed Y ≥ the line;
  "predictive" when the resting Y is nearer the line than one more step would land.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mowerlib.control.config import ControlConfig
from mowerlib.core import step_unicycle_one
from mowerlib.geometry import Geometry

__all__ = ["ReadingGate", "MissingMarkers", "LatencyPrediction", "SlowZone", "StopRule"]

Pose = tuple[float, float, float]


class ReadingGate:
    """Rejects a complete reading that cannot be right; counts the rejections. A reading no
    pose explains at all (the least-squares estimate is not finite: e.g. a false detection
    far off the mower at dusk) is refused whether or not the gate is on (`unposed`): the
    loop treats it as a miss instead of stopping on a pose it does not have."""

    def __init__(self, geometry: Geometry, config: ControlConfig) -> None:
        self.geometry = geometry
        self.config = config
        gcfg = geometry.config
        self.pixel_scale = np.array([gcfg.image_width, gcfg.image_height] * 2) / 2
        self.rejected = 0
        self.unposed = 0  # complete readings with no finite pose, refused even with the gate off
        self.reacquired = 0  # times a run of consistent refused readings replaced the reference
        self._candidate: np.ndarray | None = None  # the last reading refused on its jump/turn
        self._chain = 0  # consistent such readings in a row

    def pose_of(self, raw: np.ndarray) -> np.ndarray | None:
        """The pose estimate (3,) of a complete reading, None (counted) when it is not finite."""
        pose = self.geometry.estimate_pose(raw)[0]
        if np.isfinite(pose).all():
            return pose
        self.unposed += 1
        return None

    @property
    def enabled(self) -> bool:
        cfg = self.config
        return cfg.gate_residual_px > 0 or cfg.gate_jump_m > 0 or cfg.gate_turn_deg > 0

    def check(self, raw: np.ndarray, last_pose: np.ndarray | None) -> tuple[bool, np.ndarray]:
        """(whether `raw` (4,) passes, its pose estimate (3,)) for a complete reading;
        `last_pose` None (the first reading of a run): the residual alone decides. A run of
        `gate_reacquire_frames` readings refused only for their jump or turn, consistent with
        each other, passes at its last: the reference was wrong."""
        cfg = self.config
        pose = self.pose_of(raw)
        if pose is None:
            self._candidate, self._chain = None, 0
            return False, np.full(3, np.nan)
        residual = np.abs((self.geometry.marker_centers(pose)[0] - raw) * self.pixel_scale).max()
        if cfg.gate_residual_px > 0 and residual > cfg.gate_residual_px:
            self.rejected += 1
            self._candidate, self._chain = None, 0
            return False, pose
        if last_pose is None or not self._moved_too_far(pose, last_pose):
            self._candidate, self._chain = None, 0
            return True, pose
        consistent = self._candidate is not None and not self._moved_too_far(pose, self._candidate)
        self._chain = self._chain + 1 if consistent else 1
        self._candidate = pose
        if cfg.gate_reacquire_frames and self._chain >= cfg.gate_reacquire_frames:
            self.reacquired += 1
            self._candidate, self._chain = None, 0
            return True, pose
        self.rejected += 1
        return False, pose

    def _moved_too_far(self, pose: np.ndarray, reference: np.ndarray) -> bool:
        """Whether `pose` jumps or turns further from `reference` than the gates allow."""
        cfg = self.config
        jump = np.hypot(*(pose[:2] - reference[:2]))
        turn = math.degrees(abs(pose[2] - reference[2]))
        return bool((cfg.gate_jump_m > 0 and jump > cfg.gate_jump_m)
                    or (cfg.gate_turn_deg > 0 and turn > cfg.gate_turn_deg))  # fmt: skip


class MissingMarkers:
    """Fills a missing marker's reading and counts the misses."""

    def __init__(self, geometry: Geometry, config: ControlConfig) -> None:
        self.geometry = geometry
        self.config = config
        self.last = np.full(4, np.nan)  # the last complete (held) reading
        self.missed_in_row = 0  # frames in a row with a marker (one or both) missing
        self.lost_in_row = 0  # frames in a row with both markers missing
        self.missed_total = 0

    def fill(self, raw: np.ndarray, missing: np.ndarray, moved: Pose | None) -> tuple:
        """(held reading (4,), markers missed 0..2). `moved`: the last pose estimate carried
        through the command executed since, where a "predict" fill puts a missing marker."""
        missed = int(missing[:2].any()) + int(missing[2:].any())
        if missed == 1 and self.config.missing_marker == "predict" and moved is not None:
            fill = self.geometry.marker_centers(np.array(moved))[0]
        else:
            fill = self.last
        held = np.where(missing, fill, raw)
        self.missed_in_row = self.missed_in_row + 1 if missed else 0
        self.missed_total += missed
        self.lost_in_row = self.lost_in_row + 1 if missed == 2 else 0
        if np.isfinite(held).all():
            self.last = held
        return held, missed

    @property
    def lost(self) -> bool:
        """Too many frames in a row without both markers, or without one."""
        cfg = self.config
        return (
            self.lost_in_row >= cfg.max_missed_in_row
            or self.missed_in_row >= cfg.max_one_missed_in_row
        )

    @property
    def never_seen_too_long(self) -> bool:
        """A marker not seen yet for `max_missed_in_row` frames."""
        return self.missed_in_row >= self.config.max_missed_in_row


class LatencyPrediction:
    """The commands sent, newest last: the newest `assumed_latency_steps` are still in
    flight, the one before them ran during the last control period."""

    def __init__(self, geometry: Geometry, config: ControlConfig) -> None:
        self.geometry = geometry
        self.config = config
        self.latency = config.assumed_latency_steps
        self.sent: deque[tuple[float, float]] = deque(maxlen=self.latency + 1)

    def record(self, v: float, omega: float) -> None:
        self.sent.append((v, omega))

    @property
    def in_flight(self) -> list[tuple[float, float]]:
        """Commands sent but not yet executed under the assumed latency, oldest first."""
        return list(self.sent)[-self.latency :] if self.latency > 0 else []

    def moved(self, pose: np.ndarray | None) -> Pose | None:
        """`pose` carried through the command executed during the last period."""
        if pose is None:
            return None
        lag = self.latency + 1
        v, omega = self.sent[-lag] if len(self.sent) >= lag else (0.0, 0.0)
        return step_unicycle_one(*(float(p) for p in pose), v, omega, self.config.dt_s)

    def rest(self, pose: np.ndarray) -> Pose:
        """Where the mower comes to rest if stopped now: `pose` through the commands in flight."""
        rest = tuple(float(p) for p in pose)
        for v, omega in self.in_flight:
            rest = step_unicycle_one(*rest, v, omega, self.config.dt_s)
        return rest

    def policy_readings(self, held: np.ndarray, rest: Pose) -> np.ndarray:
        """What the policy acts on: the readings at the resting pose (Smith predictor), or
        the held ones when not compensating or nothing is in flight."""
        if self.config.compensate_latency and self.in_flight:
            return self.geometry.marker_centers(np.array(rest))[0]
        return held


class SlowZone:
    """Within `slow_zone_m` of the line, only the slowest speed: the policy's steering rate
    at it ("keep_steering"), its best slowest action ("best_slow"), or the policy's action
    slowed along its own arc ("keep_curvature": ω scaled by v_slowest / v, which turns the
    mower per metre as the chosen action would, where "keep_steering" turns it up to
    v / v_slowest times as much)."""

    def __init__(self, actions: np.ndarray, config: ControlConfig) -> None:
        self.actions = actions
        self.config = config
        self.mask = np.isclose(actions[:, 0], actions[:, 0].min())  # the slowest actions
        fastest_step = float(actions[:, 0].max()) * config.dt_s
        self.length_m = fastest_step if config.slow_zone_m is None else config.slow_zone_m

    def applies(self, y_rest: float) -> bool:
        return self.length_m > 0 and y_rest >= self.config.stop_y_m - self.length_m

    def command(self, policy, obs: np.ndarray, slow: bool) -> tuple[int, float, float]:
        """The action (an index into the table) and the command (v, ω) for `obs` (12,), at
        the slowest speed when `slow`."""
        action = self.choose(policy, obs, slow)
        v, omega = (float(x) for x in self.actions[action])
        if slow and self.config.slow_zone_mode == "keep_curvature":
            v_slowest = float(self.actions[self.mask, 0][0])
            if v > v_slowest:  # v > 0: the table's speeds are forward
                v, omega = v_slowest, omega * v_slowest / v
        return action, v, omega

    def choose(self, policy, obs: np.ndarray, slow: bool) -> int:
        """The policy's action for `obs` (12,), limited to the slowest speed when `slow`
        ("keep_curvature" keeps the policy's action: `command` slows it)."""
        q_values = getattr(policy, "q_values", None)
        if slow and self.config.slow_zone_mode == "best_slow" and q_values is not None:
            q = np.asarray(q_values(obs), dtype=float).reshape(-1)  # (A,)
            return int(np.argmax(np.where(self.mask, q, -np.inf)))
        if q_values is not None:
            action = int(np.argmax(np.asarray(q_values(obs), dtype=float).reshape(-1)))
        else:
            action = int(policy.act(obs))
        if slow and self.config.slow_zone_mode == "keep_steering" and not self.mask[action]:
            candidates = np.flatnonzero(self.mask)
            omega = self.actions[action, 1]
            action = int(candidates[np.argmin(np.abs(self.actions[candidates, 1] - omega))])
        return action


class StopRule:
    """When the loop stops the mower at the line (`stop_y_m`)."""

    def __init__(self, config: ControlConfig) -> None:
        self.config = config

    def before_policy(self, pose: np.ndarray) -> bool:
        """The paper's rule: the observed Y has reached the line."""
        return self.config.stop_rule == "paper" and pose[1] >= self.config.stop_y_m

    def after_policy(self, rest: Pose, v: float) -> bool:
        """The predictive rule: stopping now lands nearer the line than one more step of
        speed `v` from the resting pose would."""
        if self.config.stop_rule != "predictive":
            return False
        step_travel = v * self.config.dt_s * math.cos(rest[2])
        return rest[1] >= self.config.stop_y_m - step_travel / 2
