"""`mowerlib/MowerDockingMujoco-v0`: the docking task over the MuJoCo model, following
gymnasium's MuJoCo environment conventions (`gymnasium.envs.mujoco.MujocoEnv`: an MJCF model,
`frame_skip` physics steps per `step`, `do_simulation`, rendering through `MujocoRenderer`,
`MUJOCO_GL` choosing the headless backend)."""

from __future__ import annotations

import math
import os
import tempfile
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from gymnasium import spaces  # noqa: E402
from gymnasium.envs.mujoco import MujocoEnv  # noqa: E402

from mowerlib.core import (  # noqa: E402
    HISTORY_LENGTH,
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
from mowerlib.geometry import Geometry  # noqa: E402
from mowerlib.world.mujoco.config import (  # noqa: E402
    MujocoWorldConfig,
    SceneConfig,
    check_control_period,
)
from mowerlib.world.mujoco.model import CAMERA_NAME, build_model, mjcf_xml  # noqa: E402
from mowerlib.world.mujoco.plant import MujocoMower  # noqa: E402

__all__ = ["MowerDockingMujocoEnv", "ENV_ID"]

ENV_ID = "mowerlib/MowerDockingMujoco-v0"
OBSERVATION_SOURCES = ("geometry", "segmentation")


class MowerDockingMujocoEnv(CurriculumPhaseMixin, MujocoEnv):
    """
    ## Description

    The docking task of `mowerlib/MowerDocking-v0` (the paper's Section III-B) with the
    mower simulated by MuJoCo: two driven wheels with torque-limited motors and a PI speed
    loop, tyre friction on flat or bumpy ground, a 19.5 kg body, one control period of
    command latency (`MujocoWorldConfig`). A step holds the action's (v, ω) for 0.2 s: the
    wheels' speed targets ω_l,r = (v ∓ ω·b/2)/r go to `do_simulation` for `frame_skip` = 100
    physics steps of 2 ms. Use it to measure or fine-tune an agent on physics it was not
    trained on (the project trains in the kinematic simulator only).

    ## Action Space

    `Discrete(A)`: index into `config.actions` of (v m/s, ω rad/s) pairs (A = 21 by default,
    the kinematic env's table).

    ## Observation Space

    `Box(-1, 1, (12,), float32)`: the last three readings (u1, v1, u2, v2), oldest first, as
    in `MowerDockingEnv`:

    | Num    | Observation                              | Min | Max |
    |--------|------------------------------------------|-----|-----|
    | 4k + 0 | u1: stop button box center, horizontal   | -1  | 1   |
    | 4k + 1 | v1: stop button box center, vertical     | -1  | 1   |
    | 4k + 2 | u2: logo box center, horizontal          | -1  | 1   |
    | 4k + 3 | v2: logo box center, vertical            | -1  | 1   |

    `observation_source="geometry"`: the projection of the body's planar pose (fast);
    `"segmentation"`: box centers of the markers' pixels in MuJoCo's segmentation render
    (the body's tilt on bumps included; a hidden marker holds its last reading).
    `observation_commands` = k: the last k commands sent follow the readings, as in
    `MowerDockingEnv` (12 + 2k numbers).

    ## Rewards

    The paper's curriculum reward for `curriculum_phase` 1..4 on the reading after the step
    (terms `dock`, `v1_tracking`, `v2_tracking`, `u1_centering`, `u2_centering`, and ours,
    `failure`), each in `info["reward_terms"]` (see `MowerDockingEnv`).

    ## Starting State

    X ~ U(−0.2, 0.2) m, Y ~ U(−0.2, 0.2) m, θ ~ U(−30°, 30°), or
    `reset(options={"pose": (x_m, y_m, theta_deg)})`; the mower settles on the ground for
    `settle_s` before the first observation.

    ## Episode End

    1. Termination: Y ≥ 1 m (`info["end_kind"] == EndKind.DOCKED`).
    2. Termination (failure): a marker leaves the image, |X| > 1 m, Y < −1 m or |θ| > 90°.
    3. Truncation: 300 steps (60 s), set by `max_episode_steps` at registration.

    ## Arguments

    ```python
    import gymnasium as gym
    import mowerlib.world.mujoco.env  # registers the env
    env = gym.make("mowerlib/MowerDockingMujoco-v0", bumps_m=0.01, render_mode="rgb_array")
    ```

    - `curriculum_phase`: 1..4 (or `reset(options={"phase": k})`).
    - `bumps_m`: peak height of the ground's bumps (0: flat); `world`: a `MujocoWorldConfig`.
    - `scene`: a `SceneConfig` (ground texture, sun, colours).
    - `observation_source`: `"geometry"` or `"segmentation"`.
    - `render_mode`: `"rgb_array"` (the station camera's frame), `"depth_array"`, `"human"`.
    - `config`: a `DockingConfig` (actions, geometry, start, workspace, reward).

    `info` carries `pose` (X m, Y m, θ rad), `readings`, `reward_terms`, `end_kind`,
    `failure` and `curriculum_phase`.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 5}

    def __init__(
        self, curriculum_phase: int = 1, bumps_m: float = 0.0,
        world: MujocoWorldConfig | None = None, scene: SceneConfig | None = None,
        observation_source: str = "geometry", render_mode: str | None = None,
        config: DockingConfig | None = None, observation_commands: int = 0,
    ) -> None:  # fmt: skip
        if observation_source not in OBSERVATION_SOURCES:
            raise ValueError(
                f"observation_source must be one of {OBSERVATION_SOURCES}, "
                f"got {observation_source!r}"
            )
        self.config = config or DockingConfig()
        self.world = world or MujocoWorldConfig(bumps_amplitude_m=bumps_m)
        check_control_period(self.world, self.config.dt_s)
        self.scene_config = scene or SceneConfig()
        self.observation_source = observation_source
        self.geometry = Geometry(self.config.geometry)
        self.target_y = float(self.geometry.target_pose[1])
        self.target_v = self.geometry.target_v
        self.curriculum_phase = curriculum_phase
        self._options: dict[str, Any] = {}
        # gymnasium's MujocoEnv loads a model file: the generated MJCF, written out
        self._model_dir = tempfile.TemporaryDirectory(prefix="mower_mjcf_")
        path = Path(self._model_dir.name) / "mower_docking.xml"
        path.write_text(mjcf_xml(self.config.geometry, self.world, self.scene_config))
        g = self.config.geometry
        # the last k commands sent beside the readings, as the kinematic env's option
        size = observation_size(observation_commands)
        self.observation_commands = int(observation_commands)
        self._command_numbers = normalized_commands(self.config.actions)  # (A, 2)
        self.commands: deque[np.ndarray] = deque(maxlen=self.observation_commands)
        observation_space = spaces.Box(-1.0, 1.0, (size,), np.float32)
        super().__init__(str(path), self.world.substeps, observation_space, render_mode,
                         width=g.image_width, height=g.image_height,
                         camera_name=CAMERA_NAME)  # fmt: skip
        self.history: deque[tuple] = deque(maxlen=HISTORY_LENGTH)
        self._labeller = None

    # ------------------------------------------------------------------ MujocoEnv hooks
    def _initialize_simulation(self):
        """The compiled scene (ground texture and heights filled in) and the plant's data."""
        self.mower_model = build_model(self.config.geometry, self.world, self.scene_config)
        self.mower = MujocoMower((0.0, 0.0, 0.0), self.mower_model, settle=False)
        return self.mower_model.model, self.mower.data

    def _set_action_space(self):
        self.action_space = spaces.Discrete(len(self.config.actions))
        return self.action_space

    def _step_mujoco_simulation(self, ctrl, n_frames) -> None:
        """`ctrl` = the two wheels' speed targets (rad/s), held by their PI speed loops."""
        self.mower.target = np.asarray(ctrl, dtype=float)
        self.mower._physics(n_frames)

    # ------------------------------------------------------------------ the task
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = self._apply_reset_options(options)
        self._options = options
        return super().reset(seed=seed, options=options)

    def reset_model(self) -> np.ndarray:
        if "pose" in self._options:
            x, y, th_deg = (float(p) for p in self._options["pose"])
        else:
            c = self.config
            x = self.np_random.uniform(*c.start_x_m)
            y = self.np_random.uniform(*c.start_y_m)
            th_deg = self.np_random.uniform(*c.start_theta_deg)
        self.mower.place((x, y, math.radians(th_deg)))
        self.mower.in_flight = deque([(0.0, 0.0)] * self.world.command_latency_steps)
        reading, _ = self._reading()
        self.history.clear()
        self.history.extend([reading] * HISTORY_LENGTH)
        self.commands.clear()
        self.commands.extend([(0.0, 0.0)] * self.observation_commands)
        return self._observation()

    def _get_reset_info(self) -> dict[str, Any]:
        return {"pose": np.array(self.mower.pose), "curriculum_phase": self.curriculum_phase}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(
                f"action must be an index in [0, {self.action_space.n}), got {action!r}"
            )
        v, omega = self.config.actions[int(action)]
        self.mower.in_flight.append((float(v), float(omega)))  # the command latency
        v_now, w_now = self.mower.in_flight.popleft()
        self.do_simulation(np.array(self.mower.wheel_targets(v_now, w_now)), self.frame_skip)
        x, y, theta = self.mower.pose
        reading, in_view = self._reading()
        end_kind, failures = step_end(x, y, theta, in_view, self.config, self.target_y, SCALAR)
        reward, terms = reward_terms(reading, end_kind, self._phase_params, self.target_v,
                                     self.config.reward, SCALAR)  # fmt: skip
        self.history.append(reading)
        self.commands.append(self._command_numbers[int(action)])  # none kept when k = 0
        info = {
            "pose": np.array((x, y, theta)),
            "readings": np.array(reading),
            "reward_terms": terms,
            "end_kind": int(end_kind),
            "failure": [
                name for name, hit in failures.items() if hit and end_kind == EndKind.FAILED
            ],
            "curriculum_phase": self.curriculum_phase,
        }
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), bool(end_kind != EndKind.RUNNING), False, info

    def _reading(self) -> tuple[tuple, bool]:
        x, y, theta = self.mower.pose
        boxes = self.geometry.marker_boxes_one(x, y, theta)
        reading, in_view = readings_from_boxes(boxes, SCALAR)
        if self.observation_source == "segmentation":
            if self._labeller is None:
                from mowerlib.world.mujoco.camera import StationCamera

                self._labeller = StationCamera(self.mower_model)
            px, present = self._labeller.labels(self.data)
            g = self.config.geometry
            scale = np.array([g.image_width, g.image_height]) / 2
            seen = list(self.history[-1]) if self.history else list(reading)
            for m in range(2):
                if present[m]:
                    center = (px[m, :2] + px[m, 2:]) / 2 / scale - 1
                    seen[2 * m : 2 * m + 2] = [float(c) for c in center]
            reading = tuple(float(np.clip(r, -1, 1)) for r in seen)
        return reading, bool(in_view)

    def _observation(self) -> np.ndarray:
        return np.concatenate([*self.history, *self.commands]).astype(np.float32)

    def close(self) -> None:
        super().close()
        if self._labeller is not None:
            self._labeller.close()
            self._labeller = None
        self._model_dir.cleanup()


def register() -> None:
    """Register `mowerlib/MowerDockingMujoco-v0` (idempotent)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        from mowerlib.core import MAX_EPISODE_STEPS

        gym.register(ENV_ID, entry_point="mowerlib.world.mujoco.env:MowerDockingMujocoEnv",
                     max_episode_steps=MAX_EPISODE_STEPS)  # fmt: skip


register()
