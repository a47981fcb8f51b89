"""Docking as a behaviour a real mower can rely on: states, a charging check, retries from a
staging pose, undocking, and a result with an error code.

After ROS 2 Nav2's docking server (`opennav_docking`, the `DockRobot` action):

```
waiting ──markers seen──▶ approach ──at the line──▶ verify ──contact──▶ charging: NONE
   │ timeout                 │ lost / step limit       │ no contact
   ▼                         ▼                         ▼
FAILED_TO_DETECT       FAILED_TO_CONTROL         retry: reverse straight back to the staging
                       (markers lost: retry,     pose on the pose estimate, approach again
                       waiting for them where    (≤ max_retries), else FAILED_TO_CHARGE
                       it stopped, ≤ max_retries)
undock: reverse from the station to the staging pose
```

As Nav2's docking server retries an approach that failed on the way (its `max_retries`
counts every kind of failure), an approach that lost the markers is tried again: the mower
is at rest where the loop stopped it, waits for the markers as at the start (up to
`detect_timeout_s`; not seen again: FAILED_TO_DETECT, saying why) and approaches from there.
The step limit is not retried.

The camera check (`camera_check`), at every arrival at the line: where the camera puts the
mower at rest (the loop's estimate through the calibrated camera, or the nominal one when
uncalibrated, carried through the commands in flight) and the charging contact must agree.
Contact closed though the camera puts the mower well off the pads, or the contact open at
every arrival though the camera put it well on them: CAMERA_MOVED, whose detail names
`mowerlib calibrate` as the fix. The check only reads the estimate the loop already made
(no extra frame), so it never changes a trajectory, only the error code.

The approach is the control loop (`ControlLoop`, unchanged) driven by `drive`, the
evaluation's own driver; the behaviour only adds what happens around it. Whether charging
started is the plant's to say (`charging(plant)`): in the simulator the `ChargingContact`
model at the station, on a mower its charger's report (the MQTT state's `charging`).
Feedback (state, retries, elapsed time) goes to `on_feedback` at every change of state and
every period.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mowerlib.control.loop import HOLD, ControlLoop, LoopOutcome, Plant, Sensor, drive
from mowerlib.core import CONTROL_PERIOD_S
from mowerlib.core.docking import DOCK_ERROR_CODES, DOCK_STATES
from mowerlib.station import ChargingContact

__all__ = ["ERROR_CODES", "STATES", "ChargingContact", "BehaviourConfig", "Feedback",
           "DockingResult", "DockingBehaviour"]  # fmt: skip

ERROR_CODES = DOCK_ERROR_CODES  # result error code → what it means (the wire's, once)
STATES = DOCK_STATES
DARK_FRAME = 40.0  # median frame brightness (0–255) under which FAILED_TO_DETECT says "dark"
BRIGHT_FRAME = 225.0  # and over which it says "overexposed"


@dataclass(frozen=True)
class BehaviourConfig:
    """The behaviour's limits; the approach's own are the loop's `ControlConfig`."""

    detect_timeout_s: float = 5.0  # waiting for the markers before FAILED_TO_DETECT
    max_retries: int = 2  # approaches after the first
    staging_y_m: float = 0.4  # the staging pose (0, Y, 0): 0.6 m short of the line
    reverse_speed_m_s: float = 0.1  # within the mower's reverse limit (0.1 m/s)
    max_reverse_s: float = 20.0
    charge_wait_s: float = 1.0  # how long the contact may take to report
    dt_s: float = CONTROL_PERIOD_S
    camera_check_share: float = 0.5  # of the pads' reach: see `camera_check` (0: off)

    def __post_init__(self) -> None:
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be ≥ 0, got {self.max_retries}")
        if not 0 < self.reverse_speed_m_s <= 0.1:
            raise ValueError(f"reverse_speed_m_s must be in (0, 0.1] (the mower's reverse "
                             f"limit), got {self.reverse_speed_m_s}")  # fmt: skip
        if not 0 <= self.camera_check_share < 1:
            raise ValueError(f"camera_check_share must be in [0, 1) (a share of the pads' "
                             f"reach; 0 turns the check off), got {self.camera_check_share}")

    def periods(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt_s)))


@dataclass(frozen=True)
class Feedback:
    state: str
    retries: int
    elapsed_s: float
    observed_pose: tuple[float, float, float] | None


@dataclass
class DockingResult:
    success: bool
    error_code: str  # a key of ERROR_CODES
    retries: int
    elapsed_s: float  # periods × dt, waiting included
    final_pose: tuple[float, float, float]
    detail: str = ""
    charging: bool = False  # the contact closed at the end (also with camera_moved)
    approaches: list[LoopOutcome] = field(default_factory=list)
    trajectory: list = field(default_factory=list)

    def __post_init__(self) -> None:
        assert self.error_code in ERROR_CODES, self.error_code


class _Aborted(Exception):
    """Raised inside a period when `should_abort()` says the other side went away."""


class DockingBehaviour:
    """Runs `dock` or `undock` on a plant seen by a sensor. `charging(plant)` says whether
    the contact closed; `should_abort()` is asked every period (the other side gone)."""

    def __init__(self, loop: ControlLoop, config: BehaviourConfig | None = None,
                 charging: Callable[[Plant], bool] | None = None,
                 on_feedback: Callable[[Feedback], None] | None = None,
                 should_abort: Callable[[], bool] | None = None) -> None:  # fmt: skip
        self.loop = loop
        self.config = config or BehaviourConfig()
        self.contact = contact = ChargingContact(line_y_m=loop.config.stop_y_m)
        self.charging = charging or (lambda plant: contact.closed(plant.pose))
        self.on_feedback = on_feedback
        self.should_abort = should_abort or (lambda: False)

    # ------------------------------------------------------------------ dock
    def dock(self, plant: Plant, sensor: Sensor) -> DockingResult:
        self._periods, self._retries, self._state = 0, 0, ""
        approaches: list[LoopOutcome] = []
        missed: list[tuple] = []  # the camera's rest pose at each arrival without contact
        try:
            while True:
                outcome, seen = self._approach(plant, sensor)
                approaches.append(outcome)
                if not seen:
                    return self._result(plant, "failed_to_detect", approaches,
                                        self._why_not_seen())
                if outcome.reason == "markers_lost" and self._retries < self.config.max_retries:
                    self._retries += 1  # at rest where the loop stopped it: look again
                    self._set("retry")
                    continue
                if outcome.reason != "observed_y":
                    detail = outcome.reason + (f" after {self._retries} retries"
                                               if outcome.reason == "markers_lost" else "")
                    return self._result(plant, "failed_to_control", approaches, detail)
                if self._verify(plant):
                    self._set("charging")
                    moved = self.camera_check(True, [self._rest])
                    return self._result(plant, "camera_moved" if moved else "none", approaches,
                                        moved, charging=True)  # fmt: skip
                missed.append(self._rest)
                if self._retries >= self.config.max_retries:
                    moved = self.camera_check(False, missed)
                    return self._result(plant, "camera_moved" if moved else "failed_to_charge",
                                        approaches, moved or f"no contact after "
                                        f"{self._retries} retries")  # fmt: skip
                self._retries += 1
                self._set("retry")
                if not self._reverse_to_staging(plant, sensor):
                    return self._result(plant, "failed_to_stage", approaches)
        except _Aborted:
            plant.stop()
            return self._result(plant, "aborted", approaches, "stopped from outside")

    def undock(self, plant: Plant, sensor: Sensor) -> DockingResult:
        """Reverse from the station to the staging pose."""
        self._periods, self._retries, self._state = 0, 0, ""
        try:
            self._set("undock")
            ok = self._reverse_to_staging(plant, sensor)
        except _Aborted:
            plant.stop()
            return self._result(plant, "aborted", [], "stopped from outside")
        return self._result(plant, "none" if ok else "failed_to_stage", [])

    # ------------------------------------------------------------------ parts
    def _approach(self, plant: Plant, sensor: Sensor) -> tuple[LoopOutcome, bool]:
        """The control loop until it stops the mower (`drive`, the evaluation's driver);
        whether the markers were ever seen. Not seen yet, the mower waits at rest up to
        `detect_timeout_s` (the loop alone would give up sooner)."""
        loop = self.loop
        seen, waited = [False], [0]
        self._waiting: list[tuple[int, float | None]] = []  # (markers missing, brightness)
        self._set("waiting")
        limit = self.config.periods(self.config.detect_timeout_s)

        def judge(decision, observation) -> str | None:
            never_seen = not seen[0] and decision.reason in ("waiting_for_markers",
                                                             "markers_lost")  # fmt: skip
            if never_seen:
                waited[0] += 1
                frame = observation.get("frame")
                self._waiting.append((decision.missed,
                                      None if frame is None else float(np.mean(frame))))
                if decision.stop and waited[0] < limit:  # the loop gives up sooner: wait on
                    return HOLD
            elif not seen[0] and not decision.stop:
                seen[0] = True
                self._set("approach")
            if decision.stop and decision.reason == "observed_y":  # where the camera puts
                self._rest = loop.prediction.rest(decision.observed_pose)  # the mower at rest
            return "markers_lost" if never_seen and waited[0] >= limit else None

        outcome = drive(loop, plant, sensor, judge=judge,
                        after=lambda d: self._tick(None if d is None else d.observed_pose))
        return outcome, seen[0] or outcome.reason == "observed_y"

    def reach(self, pose) -> float:
        """How far `pose` is from the docked pose in units of the pads' reach: the largest
        of |X| / x_tolerance, |θ| / θ_tolerance and Y short of (or past) the line over
        y_short (y_over); ≤ 1 exactly where the contact closes."""
        c = self.contact
        x, y, theta = (float(p) for p in pose)
        dy = c.line_y_m - y
        return max(abs(x) / c.x_tolerance_m, abs(math.degrees(theta)) / c.theta_tolerance_deg,
                   dy / c.y_short_m if dy > 0 else -dy / c.y_over_m)  # fmt: skip

    def camera_check(self, closed: bool, rests: list[tuple]) -> str:
        """'' when the camera and the contact agree at the line, else CAMERA_MOVED's detail.
        With `s` = `camera_check_share`: the contact closed though the camera puts the
        mower beyond 1 + s of the pads' reach from the docked pose, or it stayed open at
        every arrival (`rests`) though the camera put the mower within 1 − s of it at one
        of them (the retries from the staging pose are for dirty pads). Why 0.5:
        with a nominal camera (the reality model's ±3 mm, ±0.2° mounting error) the estimate
        at rest was off the truth by at most 0.11 of the reach with perfect readings
        (paper90, five mounting draws) and 0.31 with the field detector (40 random-wide
        starts); an uncalibrated install that docks 4–6 cm off is 2–3 reaches out."""
        s = self.config.camera_check_share
        if s == 0:
            return ""
        reach = [self.reach(p) for p in rests]
        fix = "camera_moved: run `mowerlib calibrate`: "
        if closed and reach[-1] > 1 + s:
            x, y, th = rests[-1]
            return fix + (f"charging, but the camera puts the mower at X {100 * x:+.1f} cm, Y "
                          f"{100 * (y - self.contact.line_y_m):+.1f} cm, θ "
                          f"{math.degrees(th):+.1f}°, {reach[-1]:.1f}x the pads' reach")
        on = [k for k, r in enumerate(reach) if r <= 1 - s]
        if not closed and on:
            x, y, th = rests[on[-1]]
            return fix + (f"the camera put the mower on the pads (X {100 * x:+.1f} cm, θ "
                          f"{math.degrees(th):+.1f}°) at {len(on)} of {len(rests)} arrivals, "
                          "yet the contact never closed (else: pads or charger at fault)")
        return ""

    def _why_not_seen(self) -> str:
        """FAILED_TO_DETECT's reason: how long it waited, how many frames missed one or both
        markers, and what the frames' brightness says (too dark at dusk, or overexposed)."""
        waiting = self._waiting
        both = sum(missed >= 2 for missed, _ in waiting)
        reason = (f"no markers in {self.config.detect_timeout_s} s: {len(waiting)} frames, both "
                  f"markers missing (not detected, or rejected as no mower's) in {both}, one in "
                  f"{len(waiting) - both}")  # fmt: skip
        levels = [b for _, b in waiting if b is not None]
        if not levels:
            return reason + " (readings without frames: no light to judge)"
        median = float(np.median(levels))
        if median < DARK_FRAME:
            return (reason + f"; the frames are dark (median brightness {median:.0f}/255, under "
                    f"{DARK_FRAME}): too little light for the detector (dusk or night)")
        if median > BRIGHT_FRAME:
            return (reason + f"; the frames are overexposed (median brightness {median:.0f}/255,"
                    f" over {BRIGHT_FRAME}): sun in the lens or exposure stuck")
        return (reason + f"; the light looks usable (median brightness {median:.0f}/255): the "
                "mower out of view, the markers hidden or dirty, or another camera")

    def _verify(self, plant: Plant) -> bool:
        self._set("verify")
        for _ in range(self.config.periods(self.config.charge_wait_s)):
            if self.charging(plant):
                return True
            self._tick(None)
        return bool(self.charging(plant))

    def _reverse_to_staging(self, plant: Plant, sensor: Sensor) -> bool:
        """Straight back (ω = 0) until the mower would come to rest at the staging Y: the
        pose estimate less what the commands in flight (the loop's assumed latency) still
        move it, within half a step."""
        loop, cfg = self.loop, self.config
        step = cfg.reverse_speed_m_s * cfg.dt_s
        lead = loop.config.assumed_latency_steps * step
        missed = 0
        for _ in range(cfg.periods(cfg.max_reverse_s)):
            pose = self._estimate(sensor.observe(plant.pose))
            if pose is None:
                missed += 1
                if missed > loop.config.max_missed_in_row:
                    plant.stop()
                    return False
            else:
                missed = 0
                if pose[1] - lead <= cfg.staging_y_m + step / 2:
                    plant.stop()
                    return True
            plant.apply(-cfg.reverse_speed_m_s, 0.0)
            self._tick(pose)
        plant.stop()
        return False

    def _estimate(self, observed: dict) -> np.ndarray | None:
        if "frame" in observed:
            if self.loop.reader is None:
                raise ValueError("frames need the loop's reader (a detector)")
            readings = self.loop.reader(observed["frame"])
        else:
            readings = observed["readings"]
        readings = np.asarray(readings, dtype=float).reshape(-1)
        if not np.isfinite(readings).all():
            return None
        pose = self.loop.geometry.estimate_pose(readings)[0]
        return pose if np.isfinite(pose).all() else None  # no pose explains it: a miss

    # ------------------------------------------------------------------ bookkeeping
    def _set(self, state: str) -> None:
        self._state = state
        self._feedback(None)

    def _tick(self, pose) -> None:
        self._periods += 1
        self._feedback(pose)
        if self.should_abort():
            raise _Aborted

    def _feedback(self, pose) -> None:
        if self.on_feedback is not None:
            est = None if pose is None or not np.isfinite(pose).all() else tuple(map(float, pose))
            self.on_feedback(Feedback(self._state, self._retries,
                                      self._periods * self.config.dt_s, est))  # fmt: skip

    def _result(self, plant: Plant, code: str, approaches: list[LoopOutcome],
                detail: str = "", charging: bool = False) -> DockingResult:  # fmt: skip
        self._set("done")
        return DockingResult(code == "none", code, self._retries,
                             self._periods * self.config.dt_s, tuple(plant.pose), detail,
                             charging, approaches, list(plant.trajectory))  # fmt: skip
