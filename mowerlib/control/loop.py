"""The closed loop: readings (or frames through a reader) → the stages → (v, ω) → a plant.

One `ControlLoop` serves every setting: in-process simulation (`run_closed_loop` with a
`SimulatedMower` and a sensor from `mowerlib.sim.sensors`), the virtual mower over MQTT (the
same `run_closed_loop` with the lockstep rig's plant), and a webcam with a real mower. The
loop only sees frames (or readings) and returns commands; the caller moves the mower.

Stopping follows the paper: the mower stops when its *observed* Y — the pose estimated from
the four readings by least squares — reaches the stop line (1 m); `mowerlib.control.stages`
says what each stage adds on a real machine.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from mowerlib.control.config import ControlConfig, Decision
from mowerlib.control.stages import (
    LatencyPrediction,
    MissingMarkers,
    ReadingGate,
    SlowZone,
    StopRule,
)
from mowerlib.core import COMMAND_SIZE, HISTORY_LENGTH, READING_SIZE, command_scale, policy_commands
from mowerlib.geometry import Geometry, GeometryConfig

__all__ = ["ControlLoop", "LoopOutcome", "Plant", "Sensor", "one_sensor", "run_closed_loop",
           "drive", "drive_together", "HOLD"]  # fmt: skip


class PolicyLike(Protocol):
    def act(self, obs: np.ndarray) -> Any: ...


class ControlLoop:
    """The controller: feed it frames (with a reader) or readings; it returns `Decision`s."""

    def __init__(
        self,
        policy: PolicyLike,
        actions: np.ndarray | tuple,
        geometry: Geometry | GeometryConfig | None = None,
        reader: Callable[[np.ndarray], np.ndarray] | None = None,
        config: ControlConfig | None = None,
        policy_geometry: Geometry | GeometryConfig | None = None,
    ) -> None:
        self.policy = policy
        self.actions = np.asarray(actions, dtype=float)
        if self.actions.ndim != 2 or self.actions.shape[1] != 2:
            raise ValueError(f"actions must be an (A, 2) table of (v, ω), got {self.actions.shape}")
        n_policy = getattr(policy, "n_actions", None)
        if n_policy is not None and n_policy != len(self.actions):
            raise ValueError(
                f"the policy has {n_policy} actions but the loop's action table has "
                f"{len(self.actions)}; use the table the policy was trained with"
            )
        if isinstance(geometry, GeometryConfig) or geometry is None:
            geometry = Geometry(geometry or GeometryConfig())
        self.geometry = geometry
        # the camera the policy was trained with, when the installed one (`geometry`, e.g.
        # calibrated by `mowerlib.control.calibration`) differs: the policy is given the
        # readings that camera would have seen at the estimated pose (re-projection)
        if isinstance(policy_geometry, GeometryConfig):
            policy_geometry = Geometry(policy_geometry)
        self.policy_geometry = policy_geometry
        self.reader = reader
        self.config = config or ControlConfig()
        self.slow_zone = SlowZone(self.actions, self.config)
        self.stop_rule = StopRule(self.config)
        # a policy trained with the last commands in its observation
        # (`CurriculumConfig.observation_commands`) is given the commands this loop sent
        self.observation_commands = policy_commands(policy)
        self._command_scale = np.array(command_scale(self.actions))
        self.reset()

    def reset(self) -> None:
        self.gate = ReadingGate(self.geometry, self.config)
        self.misses = MissingMarkers(self.geometry, self.config)
        self.prediction = LatencyPrediction(self.geometry, self.config)
        self.policy_history: deque[np.ndarray] = deque(maxlen=HISTORY_LENGTH)
        k = self.observation_commands
        self.sent: deque[np.ndarray] = deque([np.zeros(COMMAND_SIZE)] * k, maxlen=k)
        self.steps = 0
        self.stopped = False
        self.last_pose: np.ndarray | None = None

    @property
    def missed_total(self) -> int:
        return self.misses.missed_total

    @property
    def rejected(self) -> int:
        """Complete readings the gate refused as implausible."""
        return self.gate.rejected

    @property
    def unposed(self) -> int:
        """Complete readings no pose explains (refused as misses, gate on or off)."""
        return self.gate.unposed

    # ------------------------------------------------------------------ one frame
    def step(self, frame: np.ndarray | None = None, readings: np.ndarray | None = None) -> Decision:
        raw = self._readings_of(frame, readings)
        self.steps += 1
        missing, pose = self._gate(raw)
        moved = self.prediction.moved(self.last_pose) if missing.any() else None
        held, missed = self.misses.fill(raw, missing, moved)
        if not np.isfinite(held).all():  # nothing seen yet for some marker: wait, don't move
            return self._wait(held, missed)
        if self.misses.lost:
            return self._stop("markers_lost", held, missed)
        self.last_pose = pose = self.geometry.estimate_pose(held)[0] if missing.any() else pose
        if self.steps > self.config.max_steps:
            return self._stop("max_steps", held, missed, pose)
        rest = self.prediction.rest(pose)
        if self.stop_rule.before_policy(pose):
            return self._stop("observed_y", held, missed, pose)
        obs = self._observation(self._policy_readings(held, pose, rest))
        if not (np.isfinite(obs).all() and np.isfinite(rest).all()):
            # the held readings no longer give a pose (a missing marker predicted far out
            # of view): stop, as when the markers are lost, rather than feed the policy NaN
            return self._stop("markers_lost", held, missed, pose)
        slow = self.slow_zone.applies(rest[1])
        action, v, omega = self.slow_zone.command(self.policy, obs, slow)
        if self.stop_rule.after_policy(rest, v):
            return self._stop("observed_y", held, missed, pose)
        self._record(v, omega)
        return Decision(v, omega, action, False, "", held, pose, missed)

    def _readings_of(self, frame: np.ndarray | None, readings: np.ndarray | None) -> np.ndarray:
        if self.stopped:
            raise RuntimeError("the loop has stopped the mower; call reset() for a new run")
        if (frame is None) == (readings is None):
            raise ValueError("give exactly one of frame (with a reader) or readings")
        if frame is not None:
            if self.reader is None:
                raise ValueError("this loop has no reader (detector) to turn frames into readings")
            readings = self.reader(frame)
        raw = np.asarray(readings, dtype=float).reshape(-1)
        if raw.shape != (READING_SIZE,):
            raise ValueError(f"readings must be 4 numbers (u1, v1, u2, v2), got shape {raw.shape}")
        return raw

    def _gate(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Which of the four numbers count as missing, and the pose of a complete reading
        that passed the gate (None otherwise: the pose comes from the filled reading)."""
        missing = ~np.isfinite(raw)
        if missing.any():
            return missing, None
        if not self.gate.enabled:
            pose = self.gate.pose_of(raw)  # None: no pose explains it, a miss
            return (missing, pose) if pose is not None else (~missing, None)
        # the first reading of a run too is checked (its residual: there is no reference yet)
        reference = self.last_pose if np.isfinite(self.misses.last).all() else None
        passed, pose = self.gate.check(raw, reference)
        return (missing, pose) if passed else (np.ones(READING_SIZE, dtype=bool), None)

    def _policy_readings(self, held: np.ndarray, pose, rest) -> np.ndarray:
        if self.policy_geometry is None:
            return self.prediction.policy_readings(held, rest)
        at = rest if self.config.compensate_latency else pose
        return self.policy_geometry.marker_centers(np.asarray(at, dtype=float))[0]

    def _observation(self, readings: np.ndarray) -> np.ndarray:
        """The policy's input (12 + 2k,): its last three readings, oldest first, then the
        last k commands this loop sent (zeros before the first), as the env builds them."""
        if not self.policy_history:
            self.policy_history.extend([readings] * HISTORY_LENGTH)
        else:
            self.policy_history.append(readings)
        return np.concatenate([*self.policy_history, *self.sent]).astype(np.float32)

    def _record(self, v: float, omega: float) -> None:
        """A command sent: for the latency prediction and the policy's command history."""
        self.prediction.record(v, omega)
        if self.observation_commands:
            self.sent.append(np.array([v, omega]) / self._command_scale)

    def _wait(self, held: np.ndarray, missed: int) -> Decision:
        if self.misses.never_seen_too_long:
            return self._stop("markers_lost", held, missed)
        self._record(0.0, 0.0)
        return Decision(0.0, 0.0, None, False, "waiting_for_markers", held,
                        np.full(3, np.nan), missed)  # fmt: skip

    def _stop(self, reason: str, held, missed: int, pose=None) -> Decision:
        self.stopped = True
        pose = np.full(3, np.nan) if pose is None else pose
        return Decision(0.0, 0.0, None, True, reason, held, pose, missed)


# ---------------------------------------------------------------------- a run
class Plant(Protocol):
    """What moves: a `SimulatedMower`, the lockstep rig's remote mower, a real one."""

    pose: tuple[float, float, float]
    trajectory: list

    def apply(self, v: float, omega: float) -> Any: ...

    def stop(self) -> Any: ...


class Sensor(Protocol):
    """What the camera sees at a pose, as the keyword `ControlLoop.step` takes it:
    {"frame": image} (with the loop's reader) or {"readings": (4,)}."""

    def observe(self, pose) -> dict[str, np.ndarray]: ...


@dataclass
class LoopOutcome:
    """One closed-loop run."""

    final_pose: tuple[float, float, float]
    steps: int
    reason: str
    missed: int
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)


# frames per detector call when runs are stepped together: the detector's CPU time per
# 320x180 frame on one thread here was 4.5 ms alone, 3.3-3.4 ms in batches of 4-16, 4.8 ms
# in one of 48 (the activations outgrow the cache)
READ_BATCH = 8
HOLD = "hold"  # a `judge`'s verdict: wait on at rest (the loop reset), as if nothing was seen


def drive(
    loop: ControlLoop,
    plant: Plant,
    sensor: Sensor,
    *,
    pace: Callable[[], bool] | None = None,
    judge: Callable[[Decision, dict], str | None] | None = None,
    after: Callable[[Decision | None], None] | None = None,
) -> LoopOutcome:
    """The one loop driver: `sensor` sees the plant's pose, `loop` decides, `plant` moves,
    until the loop stops it. The evaluation's trials (in process and over MQTT), the
    docking behaviour's approaches and `mowerlib dock` all run through here.

    - `pace()`: called before each frame (a real mower's drift-free 5 Hz schedule); False
      ends the run, reason "interrupted". None: as fast as the simulation goes.
    - `judge(decision, observation)`: may overrule a decision: `HOLD` (reset the loop,
      command zero, go on: waiting for markers longer than the loop would) or a reason
      (stop now, with it); None: as decided.
    - `after(decision)`: after each command (None after a `HOLD`'s); raise to abort.

    A sensor whose frame is None (a video ended, a camera gone) ends the run, reason
    "camera_ended". The final pose is where the mower comes to rest after the stop."""
    loop.reset()
    while True:
        if pace is not None and not pace():
            return _stopped(loop, plant, "interrupted")
        observation = sensor.observe(plant.pose)
        if "frame" in observation and observation["frame"] is None:
            return _stopped(loop, plant, "camera_ended")
        decision = loop.step(**observation)
        verdict = judge(decision, observation) if judge is not None else None
        if verdict == HOLD:
            loop.reset()
            plant.apply(0.0, 0.0)
            if after is not None:
                after(None)
            continue
        if decision.stop or verdict is not None:
            return _stopped(loop, plant, decision.reason if verdict is None else verdict)
        plant.apply(decision.v, decision.omega)
        if after is not None:
            after(decision)


def drive_together(
    loops: list[ControlLoop],
    plants: list[Plant],
    sensors: list[Sensor],
    read_batch: Callable[[np.ndarray], np.ndarray] | None = None,
    batch: int = READ_BATCH,
) -> list[LoopOutcome]:
    """`drive` (nothing paced or overruled) for many independent runs stepped together: in
    each control period every running plant is seen, the frames of that period go through
    `read_batch` ((B, H, W, 3) → (B, 4) readings; the loops' own reader when None) in one
    call per `batch` frames, each loop decides on its readings and its plant moves. A run's
    outcome is the one `drive(loop, plant, sensor)` gives when `read_batch(frames)[i]`
    equals `reader(frames[i])` (the detector's batch does; `tests/test_evaluate_batched.py`
    checks the trials)."""
    if not len(loops) == len(plants) == len(sensors):
        raise ValueError(f"give one plant and one sensor per loop, got {len(loops)} loops, "
                         f"{len(plants)} plants, {len(sensors)} sensors")  # fmt: skip
    for loop in loops:
        loop.reset()
    outcomes: list[LoopOutcome | None] = [None] * len(loops)
    running = list(range(len(loops)))
    while running:
        seen = [sensors[i].observe(plants[i].pose) for i in running]
        framed = [k for k, o in enumerate(seen) if o.get("frame") is not None]
        for c in range(0, len(framed) if read_batch is not None else 0, batch):
            chunk = framed[c : c + batch]
            readings = read_batch(np.stack([seen[k]["frame"] for k in chunk]))
            for j, k in enumerate(chunk):
                seen[k] = {"readings": readings[j]}
        still = []
        for i, observation in zip(running, seen, strict=True):
            loop, plant = loops[i], plants[i]
            if "frame" in observation and observation["frame"] is None:
                outcomes[i] = _stopped(loop, plant, "camera_ended")
                continue
            decision = loop.step(**observation)
            if decision.stop:
                outcomes[i] = _stopped(loop, plant, decision.reason)
                continue
            plant.apply(decision.v, decision.omega)
            still.append(i)
        running = still
    return outcomes  # type: ignore[return-value]


def _stopped(loop: ControlLoop, plant: Plant, reason: str) -> LoopOutcome:
    plant.stop()
    return LoopOutcome(plant.pose, loop.steps, reason, loop.missed_total,
                       list(plant.trajectory))  # fmt: skip


def run_closed_loop(
    loop: ControlLoop,
    plant: Plant,
    sensor: Sensor | None = None,
    *,
    camera: Sensor | None = None,
    truth: Sensor | None = None,
) -> LoopOutcome:
    """Drive `plant` with `loop` until the loop stops it, `sensor` seeing the plant's pose
    (`drive` with nothing overruled). The final pose is where the mower comes to rest after
    the stop (commands in flight included). `camera=` / `truth=` name the sensor by kind (a
    `RenderedCamera` through the loop's reader, a `TruthReader`); give exactly one sensor."""
    return drive(loop, plant, one_sensor(sensor, camera, truth))


def one_sensor(*given: Sensor | None) -> Sensor:
    """The one sensor among `given` (the others None), or a clear error."""
    sensors = [s for s in given if s is not None]
    if len(sensors) != 1:
        raise ValueError(f"give exactly one sensor (sensor, camera= or truth=), got {len(sensors)}")
    return sensors[0]
