"""The closed loop: camera → detector → reading history → policy → (v, ω) → mower.

One `ControlLoop` serves every setting: in-process simulation (`run_closed_loop` with a
`SimulatedMower` and a `RenderedCamera`), the virtual mower over MQTT, and a webcam with a
real mower. The loop only sees frames (or readings) and returns commands; the caller moves
the mower.

Stopping follows the paper: the mower stops when its *observed* Y — the pose estimated from
the four readings by least squares — reaches the stop line (1 m). Two refinements make the
stop land close to the line on a real machine, both switchable in `ControlConfig`:

- `stop_rule="predictive"` (default) stops when the observed Y plus the travel of the
  commands still in flight (the known command latency) is nearer the line than one more step
  would be; `"paper"` stops at the first observed Y ≥ 1 m.
- `slow_zone_m`: within this distance of the line only the slowest speed is used — the
  policy's steering at the slowest speed (`slow_zone_mode="keep_steering"`, default) or its
  best slowest action (`"best_slow"`) — so the final step is short.
- `compensate_latency`: the policy acts on the readings predicted for the moment its command
  takes effect (the pose estimate carried through the commands still in flight: a Smith
  predictor), so a policy trained without delay sees the world as it did in training.

A missed detection holds that marker's last reading and is counted. With
`missing_marker="predict"` (default) the held reading moves with the mower: the missing marker
is put where the last pose estimate, carried through the command executed since (the known
latency), says it is, and the marker still seen corrects the pose; `"hold"` keeps the stale
reading as it was. After `max_missed_in_row` frames in a row with both markers missing, or
`max_one_missed_in_row` frames with one missing (the other still fixes the lateral offset),
the loop stops the mower ("markers lost"). The longer limit for one marker is measured: a
red body around the red stop button made the field detector lose the button for the last
half metre of a trial, and five frames stopped the mower 23 cm short.
A reading that cannot be right is treated as a miss too: one whose two markers no rigid mower
explains (least-squares residual above `gate_residual_px`, e.g. a red flower taken for the stop
button), or whose pose jumps further than the mower can move (`gate_jump_m`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.reality import RealityConfig, SimulatedMower
from mowerlib.sim.kinematics import step_unicycle_one

__all__ = [
    "ControlConfig",
    "ControlLoop",
    "Decision",
    "RenderedCamera",
    "VideoCamera",
    "TruthReader",
    "run_closed_loop",
    "LoopOutcome",
    "STOP_RULES",
]

STOP_RULES = ("predictive", "paper")
HISTORY = 3


class PolicyLike(Protocol):
    def act(self, obs: np.ndarray) -> Any: ...


@dataclass(frozen=True)
class ControlConfig:
    """How the loop decides; defaults are the evaluated ones."""

    stop_y_m: float = 1.0  # the stop line (the paper's: observed Y exceeds 1 m)
    stop_rule: str = "predictive"  # "predictive" or "paper" (see module doc)
    assumed_latency_steps: int = 1  # command latency the loop expects when predicting a stop
    slow_zone_m: float | None = 0.08  # within this of the line only the slowest speed; None:
    # one step at the fastest speed (its overshoot is what the slow zone avoids); 0 disables.
    # 0.08 m, tuned on random starts (3 × 150, seeds 11–13; never the 90-trial grid) with the
    # field detector and the default reality: MAE θ 0.48 / 0.43 / 0.52° against 0.61 / 0.51 /
    # 0.60° for one fastest step, MAE X unchanged (0.21 / 0.37 / 0.57 cm), 0.12 m worse
    slow_zone_mode: str = "keep_steering"  # or "best_slow": the policy's best slowest action
    compensate_latency: bool = True  # feed the policy the readings predicted past the latency
    max_missed_in_row: int = 5  # frames with both markers missing before the loop stops the mower
    max_one_missed_in_row: int = 15  # frames with one marker missing before it stops (3 s)
    missing_marker: str = "predict"  # a missing marker's reading: "predict" (moved) or "hold"
    max_steps: int = 300  # 60 s at 5 Hz
    dt_s: float = 0.2
    gate_residual_px: float = 4.0  # a reading no rigid mower explains this well is a miss (0: off)
    gate_jump_m: float = 0.15  # a reading whose pose jumps further than this is a miss (0: off)
    gate_turn_deg: float = 15.0  # ... or turns further than this in one frame (0: off)

    def __post_init__(self) -> None:
        if self.stop_rule not in STOP_RULES:
            raise ValueError(f"stop_rule must be one of {STOP_RULES}, got {self.stop_rule!r}")
        if self.slow_zone_mode not in ("keep_steering", "best_slow"):
            raise ValueError(
                f"slow_zone_mode must be 'keep_steering' or 'best_slow', "
                f"got {self.slow_zone_mode!r}"
            )
        if self.max_missed_in_row < 1:
            raise ValueError(f"max_missed_in_row must be ≥ 1, got {self.max_missed_in_row}")
        if self.max_one_missed_in_row < self.max_missed_in_row:
            raise ValueError(
                f"max_one_missed_in_row ({self.max_one_missed_in_row}) must be ≥ "
                f"max_missed_in_row ({self.max_missed_in_row}): one marker seen is better "
                "than none"
            )
        if self.missing_marker not in ("predict", "hold"):
            raise ValueError(
                f"missing_marker must be 'predict' or 'hold', got {self.missing_marker!r}"
            )


@dataclass
class Decision:
    """What the loop decided for one frame."""

    v: float
    omega: float
    action: int | None  # index into the action table; None for a stop or a wait
    stop: bool
    reason: str  # "", "observed_y", "markers_lost", "max_steps", "waiting_for_markers"
    readings: np.ndarray  # the (held) reading used, (4,)
    observed_pose: np.ndarray  # (3,) X m, Y m, θ rad estimated from the readings
    missed: int  # markers missing in this frame (0..2)


class ControlLoop:
    """The controller: feed it frames (with a reader) or readings; it returns `Decision`s."""

    def __init__(
        self,
        policy: PolicyLike,
        actions: np.ndarray | tuple,
        geometry: Geometry | GeometryConfig | None = None,
        reader: Callable[[np.ndarray], np.ndarray] | None = None,
        config: ControlConfig | None = None,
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
        self.reader = reader
        self.config = config or ControlConfig()
        self.slowest = float(self.actions[:, 0].min())
        zone = self.config.slow_zone_m
        fastest_step = float(self.actions[:, 0].max()) * self.config.dt_s
        self.slow_zone = fastest_step if zone is None else zone
        self.slow_mask = np.isclose(self.actions[:, 0], self.slowest)
        self.reset()

    def reset(self) -> None:
        self.history: deque[np.ndarray] = deque(maxlen=HISTORY)
        self.last = np.full(4, np.nan)
        self.policy_history: deque[np.ndarray] = deque(maxlen=HISTORY)
        # the last commands sent, (v, ω), newest last: the newest `assumed_latency_steps` are
        # still in flight, the one before them ran during the last control period
        self.sent: deque[tuple[float, float]] = deque(
            maxlen=self.config.assumed_latency_steps + 1
        )
        self.missed_in_row = 0  # frames in a row with a marker (one or both) missing
        self.lost_in_row = 0  # frames in a row with both markers missing
        self.missed_total = 0
        self.steps = 0
        self.stopped = False
        self.rejected = 0
        self.last_pose: np.ndarray | None = None

    @property
    def in_flight(self) -> list[tuple[float, float]]:
        """Commands sent but not yet executed under the assumed latency, oldest first."""
        latency = self.config.assumed_latency_steps
        return list(self.sent)[-latency:] if latency > 0 else []

    # ------------------------------------------------------------------ one frame
    def step(self, frame: np.ndarray | None = None, readings: np.ndarray | None = None) -> Decision:
        if self.stopped:
            raise RuntimeError("the loop has stopped the mower; call reset() for a new run")
        if (frame is None) == (readings is None):
            raise ValueError("give exactly one of frame (with a reader) or readings")
        if frame is not None:
            if self.reader is None:
                raise ValueError("this loop has no reader (detector) to turn frames into readings")
            readings = self.reader(frame)
        raw = np.asarray(readings, dtype=float).reshape(-1)
        if raw.shape != (4,):
            raise ValueError(f"readings must be 4 numbers (u1, v1, u2, v2), got shape {raw.shape}")
        self.steps += 1
        missing = ~np.isfinite(raw)
        if not missing.any() and np.isfinite(self.last).all() and self._implausible(raw):
            missing[:] = True  # the whole reading is rejected: hold the last one
            self.rejected += 1
        missed = int(missing[:2].any()) + int(missing[2:].any())
        held = np.where(missing, self._fill_for_missing(missed), raw)
        if missed:
            self.missed_in_row += 1
            self.missed_total += missed
        else:
            self.missed_in_row = 0
        self.lost_in_row = self.lost_in_row + 1 if missed == 2 else 0
        if not np.isfinite(held).all():  # nothing seen yet for some marker: wait, don't move
            if self.missed_in_row >= self.config.max_missed_in_row:
                return self._stop("markers_lost", held, missed)
            self.sent.append((0.0, 0.0))
            return Decision(0.0, 0.0, None, False, "waiting_for_markers", held,
                            np.full(3, np.nan), missed)  # fmt: skip
        self.last = held
        if (
            self.lost_in_row >= self.config.max_missed_in_row
            or self.missed_in_row >= self.config.max_one_missed_in_row
        ):
            return self._stop("markers_lost", held, missed)
        if not self.history:
            self.history.extend([held] * HISTORY)
        else:
            self.history.append(held)
        pose = self.geometry.estimate_pose(held)[0]
        self.last_pose = pose
        if self.steps > self.config.max_steps:
            return self._stop("max_steps", held, missed, pose)

        # where the mower will be once the commands in flight have run: where it comes to rest
        # if we stop now, and (with `compensate_latency`) what the policy should act on — a
        # Smith predictor, so the policy sees the world as in training, without the delay
        rest = tuple(float(p) for p in pose)
        in_flight = self.in_flight
        for v_sent, w_sent in in_flight:
            rest = step_unicycle_one(*rest, v_sent, w_sent, self.config.dt_s)
        y_rest = rest[1]
        line = self.config.stop_y_m
        if self.config.stop_rule == "paper" and pose[1] >= line:
            return self._stop("observed_y", held, missed, pose)
        if self.config.compensate_latency and in_flight:
            predicted = self.geometry.marker_centers(np.array(rest))[0]
        else:
            predicted = held
        if not self.policy_history:
            self.policy_history.extend([predicted] * HISTORY)
        else:
            self.policy_history.append(predicted)
        obs = np.concatenate(list(self.policy_history)).astype(np.float32)  # (12,) oldest first
        slow = self.slow_zone > 0 and y_rest >= line - self.slow_zone
        action = self._choose(obs, slow)
        v, omega = (float(x) for x in self.actions[action])
        if self.config.stop_rule == "predictive":
            step_travel = v * self.config.dt_s * math.cos(rest[2])
            if y_rest >= line - step_travel / 2:  # stopping now lands nearer the line
                return self._stop("observed_y", held, missed, pose)
        self.sent.append((v, omega))
        return Decision(v, omega, action, False, "", held, pose, missed)

    def _fill_for_missing(self, missed: int) -> np.ndarray:
        """The readings (4,) that stand in for missing ones: the last held readings, or with
        `missing_marker="predict"` and one marker missing, the markers where the last pose
        estimate carried through the command executed since puts them."""
        if missed != 1 or self.config.missing_marker != "predict" or self.last_pose is None:
            return self.last
        lag = self.config.assumed_latency_steps + 1
        v, omega = self.sent[-lag] if len(self.sent) >= lag else (0.0, 0.0)
        moved = step_unicycle_one(*(float(p) for p in self.last_pose), v, omega, self.config.dt_s)
        return self.geometry.marker_centers(np.array(moved))[0]

    def _implausible(self, raw: np.ndarray) -> bool:
        """True when a complete reading is inconsistent with a rigid mower or jumps."""
        cfg = self.config
        if cfg.gate_residual_px <= 0 and cfg.gate_jump_m <= 0 and cfg.gate_turn_deg <= 0:
            return False
        pose = self.geometry.estimate_pose(raw)[0]
        if cfg.gate_residual_px > 0:
            gcfg = self.geometry.config
            scale = np.array([gcfg.image_width, gcfg.image_height] * 2) / 2
            fit = self.geometry.marker_centers(pose)[0]
            if np.abs((fit - raw) * scale).max() > cfg.gate_residual_px:
                return True
        if self.last_pose is not None:
            if cfg.gate_jump_m > 0 and np.hypot(*(pose[:2] - self.last_pose[:2])) > cfg.gate_jump_m:
                return True
            turn = math.degrees(abs(pose[2] - self.last_pose[2]))
            if cfg.gate_turn_deg > 0 and turn > cfg.gate_turn_deg:
                return True
        return False

    def _choose(self, obs: np.ndarray, slow: bool) -> int:
        q_values = getattr(self.policy, "q_values", None)
        if slow and self.config.slow_zone_mode == "best_slow" and q_values is not None:
            q = np.asarray(q_values(obs), dtype=float).reshape(-1)  # (A,)
            return int(np.argmax(np.where(self.slow_mask, q, -np.inf)))
        if q_values is not None:
            action = int(np.argmax(np.asarray(q_values(obs), dtype=float).reshape(-1)))
        else:
            action = int(self.policy.act(obs))
        if slow and not self.slow_mask[action]:  # same steering, slowest speed
            omega = self.actions[action, 1]
            candidates = np.flatnonzero(self.slow_mask)
            action = int(candidates[np.argmin(np.abs(self.actions[candidates, 1] - omega))])
        return action

    def _stop(self, reason: str, held, missed: int, pose=None) -> Decision:
        self.stopped = True
        pose = np.full(3, np.nan) if pose is None else pose
        return Decision(0.0, 0.0, None, True, reason, held, pose, missed)


# ---------------------------------------------------------------------- camera sources
class RenderedCamera:
    """Frames rendered at the mower's true pose, sim or field style, seen by the camera as
    installed (its true geometry), with the reality model's extra sensor noise.

    The field scene (ground, distractors, light) is fixed for one `RenderedCamera`, as it is
    for one real trial; only the mower moves and the sensor noise changes frame to frame.
    """

    def __init__(
        self, style: str, geometry_config: GeometryConfig, seed: int, image_noise_sigma: float = 0.0
    ) -> None:
        from mowerlib.sim.field import FieldRenderer, FieldStyleConfig
        from mowerlib.sim.render import SimRenderer

        if style not in ("sim", "field"):
            raise ValueError(f"style must be 'sim' or 'field', got {style!r}")
        self.style = style
        self.noise = image_noise_sigma
        self.rng = np.random.default_rng([seed, 1])
        self.scene_seed = seed
        if style == "sim":
            self._sim = SimRenderer(Geometry(geometry_config))
        else:
            fixed = FieldStyleConfig(n_textures=1, camera_jitter_m=0.0, camera_jitter_deg=0.0,
                                     occlusion_probability=0.0)  # fmt: skip
            self._field = FieldRenderer(geometry_config, fixed, seed=seed)

    def capture(self, pose) -> np.ndarray:
        if self.style == "sim":
            image = self._sim.render(*pose)
        else:  # the same scene draws every frame: re-seed the scene's generator
            image = self._field.render(pose, np.random.default_rng([self.scene_seed, 0])).image
        if self.noise > 0:
            noisy = image + self.rng.normal(0, self.noise, image.shape)
            image = np.clip(noisy, 0, 255).astype(np.uint8)
        return image


class VideoCamera:
    """Frames from a video file or a webcam index through OpenCV, as RGB at the given size."""

    def __init__(self, source: str | int, size: tuple[int, int] = (320, 180)) -> None:
        import cv2

        if isinstance(source, str) and source.isdigit():
            source = int(source)
        if isinstance(source, str) and not Path(source).exists():
            raise FileNotFoundError(f"video file {source} not found")
        self.capture_device = cv2.VideoCapture(source)
        if not self.capture_device.isOpened():
            raise ValueError(f"cannot open camera or video {source!r}")
        self.size = size

    def capture(self, pose=None) -> np.ndarray | None:
        import cv2

        ok, bgr = self.capture_device.read()
        if not ok:
            return None  # end of the video, or the camera went away
        if bgr.shape[1::-1] != self.size:
            bgr = cv2.resize(bgr, self.size, interpolation=cv2.INTER_AREA)
        return bgr[..., ::-1].copy()

    def close(self) -> None:
        self.capture_device.release()


class TruthReader:
    """Perfect readings from the installed camera's geometry, with optional reading noise and
    dropped detections (the reality model's perfect-readings knobs)."""

    def __init__(self, geometry_config: GeometryConfig, reality: RealityConfig, seed: int) -> None:
        self.geometry = Geometry(geometry_config)
        self.reality = reality
        self.rng = np.random.default_rng([seed, 2])
        cfg = geometry_config
        self.pixel = np.array([2 / cfg.image_width, 2 / cfg.image_height] * 2)

    def read(self, pose) -> np.ndarray:
        r = self.geometry.marker_centers(np.asarray(pose, dtype=float))[0].copy()
        if self.reality.reading_noise_px > 0:
            r += self.rng.normal(0, self.reality.reading_noise_px, 4) * self.pixel
        if self.reality.drop_probability > 0:
            for m in range(2):
                if self.rng.random() < self.reality.drop_probability:
                    r[2 * m : 2 * m + 2] = np.nan
        return r


# ---------------------------------------------------------------------- in-process run
@dataclass
class LoopOutcome:
    """One closed-loop run."""

    final_pose: tuple[float, float, float]
    steps: int
    reason: str
    missed: int
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)


def run_closed_loop(
    loop: ControlLoop,
    mower: SimulatedMower,
    camera: RenderedCamera | None = None,
    truth: TruthReader | None = None,
) -> LoopOutcome:
    """Drive `mower` with `loop` until the loop stops it: frames from `camera` (through the
    loop's detector) or readings from `truth`. The final pose is where the mower comes to
    rest after the stop (commands in flight included)."""
    if (camera is None) == (truth is None):
        raise ValueError("give exactly one of camera (with a detector) or truth readings")
    loop.reset()
    while True:
        if camera is not None:
            decision = loop.step(frame=camera.capture(mower.pose))
        else:
            decision = loop.step(readings=truth.read(mower.pose))
        if decision.stop:
            mower.stop()
            return LoopOutcome(mower.pose, loop.steps, decision.reason, loop.missed_total,
                               list(mower.trajectory))  # fmt: skip
        mower.apply(decision.v, decision.omega)
