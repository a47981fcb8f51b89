"""The docking environment: one mower, one camera, the paper's curriculum reward."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mowerlib.core import (
    COMMAND_SIZE,
    HISTORY_LENGTH,
    READING_SIZE,
    SCALAR,
    CurriculumPhaseMixin,
    DockingConfig,
    EndKind,
    normalized_commands,
    observation_size,
    readings_from_boxes,
    reward_terms,
    step_end,
)
from mowerlib.core.kinematics import advance, arc_terms
from mowerlib.geometry import Geometry
from mowerlib.sim.render import ColorMarkerReader, SimRenderer

__all__ = [
    "MowerDockingEnv",
    "OBSERVATION_SOURCES",
    "MarkerReader",
    "check_pose_option",
    "check_action_index",
]

OBSERVATION_SOURCES = ("geometry", "image")

MarkerReader = Callable[[np.ndarray], Sequence[float]]
"""image (H, W, 3) uint8 → (u1, v1, u2, v2), NaN for a marker that was not found."""


class MowerDockingEnv(CurriculumPhaseMixin, gym.Env):
    """
    ## Description

    A robot mower approaches its charging station, seen only by a camera at the station that
    reports the normalized bounding-box centers of two markers on the mower's top: the stop
    button (front) and the logo (rear). The agent drives the mower with discrete (velocity,
    steering-rate) commands at 5 Hz and must stop it at the docking pose X = 0, Y = 1 m,
    θ = 0 (Taghibakhshi, Ogden and West, "Local Navigation and Docking of an Autonomous Robot
    Mower using Reinforcement Learning and Computer Vision", Section III-B).

    Frame: X lateral, Y toward the station, θ the heading from +Y, counter-clockwise; the pose
    is the rear axle's. Kinematics: unicycle, integrated exactly over dt = 0.2 s.

    ## Action Space

    `Discrete(A)`: index into the action table `config.actions` of (v m/s, ω rad/s) pairs.
    The default is every pair of v ∈ {0.05, 0.1, 0.2} m/s and
    ω ∈ {−0.6, −0.3, −0.1, 0, 0.1, 0.3, 0.6} rad/s (A = 21), speed-major.

    ## Observation Space

    `Box(-1, 1, (12,), float32)`: the last three readings, oldest first. Each reading is

    | Num    | Observation                              | Min | Max |
    |--------|------------------------------------------|-----|-----|
    | 4k + 0 | u1: stop button box center, horizontal   | -1  | 1   |
    | 4k + 1 | v1: stop button box center, vertical     | -1  | 1   |
    | 4k + 2 | u2: logo box center, horizontal          | -1  | 1   |
    | 4k + 3 | v2: logo box center, vertical            | -1  | 1   |

    for k = 0 (oldest), 1, 2 (newest). u grows to the image's right, v downward. At reset the
    history is filled with the first reading. With `observation_source="geometry"` the
    readings are the exact box centers of the projected markers; with `"image"` the env
    renders the camera image and passes it to `marker_reader` (default: a color-threshold
    reader for sim-style images); a marker the reader misses (NaN) holds its last reading,
    counted in `info["missed_readings"]`. Readings are clipped to [-1, 1] (a marker leaving
    the image ends the episode).

    With `observation_commands` = k > 0 the observation is `Box(-1, 1, (12 + 2k,))`: the
    readings, then the last k commands sent, oldest first, each (v / max|v|, ω / max|ω|)
    over the action table; zeros at reset (at rest). With a command latency the command in
    flight is part of the state (`CurriculumConfig.observation_commands`).

    ## Rewards

    The paper's curriculum reward for phase i = 1..4 (`curriculum_phase`), with
    (c1, c2) = (0.05, 2), (0.05, 5), (0.02, 5), (0.02, 10) and R = 0, 150, 150, 150:

    - Y ≥ 1 m and |u1|, |u2| < c1: R (term `dock`)
    - Y ≥ 1 m and |u1|, |u2| < 2·c1: 0
    - otherwise: −(10·|v1 − v1⁰| + 10·|v2 − v2⁰| + c2·|u1| + c2·|u2|) (terms `v1_tracking`,
      `v2_tracking`, `u1_centering`, `u2_centering`)

    with v1⁰, v2⁰ the markers' v at the target pose, computed on the reading after the step.
    Ours, beyond the paper: a one-off `failure` term of −`config.reward.failure_penalty` (300)
    when the episode fails. Each term is in `info["reward_terms"]`.

    ## Starting State

    X ~ U(−0.2, 0.2) m, Y ~ U(−0.2, 0.2) m, θ ~ U(−30°, 30°) (the paper's), or an exact pose
    with `reset(options={"pose": (x_m, y_m, theta_deg)})`.

    ## Episode End

    1. Termination: Y ≥ 1 m (docked; `info["end_kind"] == EndKind.DOCKED`).
    2. Termination (failure): a marker's bounding box leaves the image, |X| leaves
       `config.workspace_x_m`, Y < `config.workspace_y_min_m` or |θ| > 90°
       (`info["end_kind"] == EndKind.FAILED`, `info["failure"]` says which).
    3. Truncation: 300 steps (60 s), set by `max_episode_steps` at registration.

    ## Arguments

    ```python
    import gymnasium as gym
    import mowerlib.sim  # registers the env
    env = gym.make("mowerlib/MowerDocking-v0", curriculum_phase=1,
                   observation_source="geometry", render_mode="rgb_array")
    ```

    - `curriculum_phase`: 1..4, also settable between episodes (`env.unwrapped.curriculum_phase
      = 3` or `reset(options={"phase": 3})`).
    - `observation_source`: `"geometry"` (fast, exact) or `"image"`.
    - `marker_reader`: the image → readings callable for `"image"` (a detector).
    - `render_mode`: `"rgb_array"` gives the camera image.
    - `config`: a `DockingConfig` (action table, geometry, start, workspace, reward weights).
    - `observation_commands`: the last k commands beside the readings (default 0: the paper's).

    `info` carries `pose` (X m, Y m, θ rad, the true pose), `readings` (the newest reading),
    `reward_terms`, `end_kind`, `failure`, `curriculum_phase` and `missed_readings`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        curriculum_phase: int = 1,
        observation_source: str = "geometry",
        marker_reader: MarkerReader | None = None,
        render_mode: str | None = None,
        config: DockingConfig | None = None,
        observation_commands: int = 0,
    ) -> None:
        self.config = config if config is not None else DockingConfig()
        if not isinstance(self.config, DockingConfig):
            raise TypeError(f"config must be a DockingConfig, got {type(self.config).__name__}")
        if observation_source not in OBSERVATION_SOURCES:
            raise ValueError(
                f"observation_source must be one of {OBSERVATION_SOURCES}, "
                f"got {observation_source!r}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.observation_source = observation_source
        self.render_mode = render_mode
        self.geometry = Geometry(self.config.geometry)
        self.renderer = SimRenderer(self.geometry)
        if marker_reader is not None and not callable(marker_reader):
            raise TypeError(
                f"marker_reader must be callable image → readings, got {marker_reader!r}"
            )
        self.marker_reader = marker_reader if marker_reader is not None else ColorMarkerReader()
        self._phase_params = self.config.reward.phase(curriculum_phase)
        self._curriculum_phase = int(curriculum_phase)

        self._actions = tuple((float(v), float(w)) for v, w in self.config.actions)
        # per-action (chord, half turn, turn) of the exact arc step, as the vector env's
        self._arcs = tuple(arc_terms(v, w, self.config.dt_s, SCALAR) for v, w in self._actions)
        self.action_space = spaces.Discrete(len(self._actions))
        size = observation_size(observation_commands)
        self.observation_commands = int(observation_commands)
        self._command_numbers = tuple(map(tuple, normalized_commands(self._actions).tolist()))
        self._commands: list[float] = []
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)

        self._target_v = self.geometry.target_v
        self._target_y = float(self.geometry.target_pose[1])  # a float: the step runs on floats
        self._pose = (0.0, 0.0, 0.0)
        self._history: list[float] = []
        self._reading = (0.0, 0.0, 0.0, 0.0)
        self._missed = 0
        self.trajectory: list[tuple[float, float, float]] = []

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = self._apply_reset_options(options)
        if options.get("pose") is not None:
            pose = check_pose_option(options["pose"], self.config, self.geometry)[0]
        else:
            low, high = self.config.start_low_high()
            pose = self.np_random.uniform(low, high)
        self._pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._missed = 0
        self.trajectory = [self._pose]
        reading, _ = self._read(*self._pose, previous=None)
        self._reading = reading
        self._history = list(reading) * HISTORY_LENGTH
        self._commands = [0.0] * (COMMAND_SIZE * self.observation_commands)
        info = self._info(reading, None, EndKind.RUNNING, "")
        return np.array(self._history + self._commands, dtype=np.float32), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        index = check_action_index(action, len(self._actions))
        cfg = self.config
        x, y, theta = advance(*self._pose, *self._arcs[index], SCALAR)
        self._pose = (x, y, theta)
        self.trajectory.append(self._pose)

        reading, in_view = self._read(x, y, theta, previous=self._reading)
        end_kind, failures = step_end(x, y, theta, in_view, cfg, self._target_y, SCALAR)
        failed = end_kind == EndKind.FAILED
        failure = next((name for name, hit in failures.items() if hit), "") if failed else ""
        self._reading = reading
        history = self._history
        del history[:READING_SIZE]
        history.extend(reading)
        reward, terms = reward_terms(
            reading, end_kind, self._phase_params, self._target_v, cfg.reward, SCALAR
        )
        if self._commands:  # the command just sent, newest last
            del self._commands[:COMMAND_SIZE]
            self._commands.extend(self._command_numbers[index])
        info = self._info(reading, terms, end_kind, failure)
        obs = np.array(history + self._commands, dtype=np.float32)
        return obs, reward, end_kind != EndKind.RUNNING, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn('render() called with render_mode=None; use render_mode="rgb_array"')
            return None
        return self.renderer.render(*self._pose)

    # ------------------------------------------------------------------ internals
    def _read(
        self, x: float, y: float, theta: float, previous: tuple[float, ...] | None
    ) -> tuple[tuple[float, float, float, float], bool]:
        """The reading after a move, clipped to [-1, 1], and whether both markers are in view."""
        boxes = self.geometry.marker_boxes_one(x, y, theta)
        reading, in_view = readings_from_boxes(boxes, SCALAR)
        if self.observation_source == "image":
            raw = self._read_image(x, y, theta, previous)
            reading = SCALAR.clip_reading(tuple(0.0 if math.isnan(r) else r for r in raw))
        return reading, in_view  # type: ignore[return-value]

    def _read_image(
        self, x: float, y: float, theta: float, previous: tuple[float, ...] | None
    ) -> tuple[float, ...]:
        image = self.renderer.render(x, y, theta)
        raw = np.asarray(self.marker_reader(image), dtype=float).reshape(-1)
        if raw.shape != (READING_SIZE,):
            raise ValueError(
                f"marker_reader must return 4 numbers (u1, v1, u2, v2), got shape {raw.shape}"
            )
        out = list(raw)
        for m in range(2):
            if not (math.isfinite(out[2 * m]) and math.isfinite(out[2 * m + 1])):
                self._missed += 1
                if previous is not None:  # hold the last reading of this marker
                    out[2 * m], out[2 * m + 1] = previous[2 * m], previous[2 * m + 1]
        return tuple(out)

    def _info(
        self,
        reading: tuple[float, ...],
        terms: dict[str, float] | None,
        end_kind: int,
        failure: str,
    ) -> dict[str, Any]:
        return {
            "pose": self._pose,
            "readings": reading,
            "reward_terms": terms if terms is not None else {},
            "end_kind": end_kind,
            "failure": failure,
            "curriculum_phase": self._curriculum_phase,
            "missed_readings": self._missed,
        }


def check_action_index(action: Any, n_actions: int) -> int:
    """An action as a Python int in 0..n_actions−1, or a clear error naming the value."""
    if isinstance(action, int | np.integer) and not isinstance(action, bool):
        index = int(action)
    elif isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu":
        index = int(action)
    else:
        raise ValueError(
            f"action must be an integer index in 0..{n_actions - 1}, got {action!r} "
            f"({type(action).__name__})"
        )
    if not 0 <= index < n_actions:
        raise ValueError(f"action must be an integer index in 0..{n_actions - 1}, got {index}")
    return index


def check_pose_option(pose: Any, config: DockingConfig, geometry: Geometry) -> np.ndarray:
    """Validate start poses given as (x m, y m, θ deg), one or (N, 3); returns (N, 3) in rad."""
    arr = np.asarray(pose, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(
            f"options['pose'] must be (x_m, y_m, theta_deg) or an (N, 3) array of them, "
            f"got shape {np.shape(pose)}"
        )
    for row in arr:
        x, y, th = row
        if not np.isfinite(row).all():
            raise ValueError(f"options['pose'] must be finite, got {tuple(row.tolist())}")
        (xlo, xhi), ylo = config.workspace_x_m, config.workspace_y_min_m
        y_target = geometry.target_pose[1]
        if not (xlo <= x <= xhi and ylo <= y < y_target and abs(th) <= config.max_heading_deg):
            raise ValueError(
                f"options['pose'] {tuple(row.tolist())} (x m, y m, θ deg) is outside the "
                f"workspace: need {xlo} ≤ x ≤ {xhi}, {ylo} ≤ y < {y_target} (the target Y) and "
                f"|θ| ≤ {config.max_heading_deg}°"
            )
    out = arr.copy()
    out[:, 2] = np.radians(arr[:, 2])
    in_view = geometry.markers_in_view(out)
    if not in_view.all():
        bad = arr[~in_view][0].tolist()
        raise ValueError(
            f"options['pose'] {tuple(bad)} (x m, y m, θ deg) puts a marker outside the camera "
            f"image; choose a pose where both markers are in view"
        )
    return out
