"""What the camera sees in simulation, as `Sensor`s of the control loop (`observe(pose)`):
frames rendered at the mower's true pose, or the installed camera's perfect readings.

They never ship to a mower: the real setting's sensor is `mowerlib.control.VideoCamera`.
"""

from __future__ import annotations

import numpy as np

from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.reality import RealityConfig, add_image_noise

__all__ = ["RenderedCamera", "TruthReader"]


class RenderedCamera:
    """Frames rendered at the mower's true pose, sim or field style, seen by the camera as
    installed (its true geometry), with the reality model's extra sensor noise.

    The field scene (ground, distractors, light) is fixed for one `RenderedCamera`, as it is
    for one real trial; only the mower moves and the sensor noise changes frame to frame.
    `light` names the sun elevations a trial's scene is drawn at (`mowerlib.sim.daylight`):
    "daytime" (Table I's conditions), "dusk", or "whole-day".
    """

    def __init__(
        self, style: str, geometry_config: GeometryConfig, seed: int,
        image_noise_sigma: float = 0.0, light: str = "daytime",
    ) -> None:
        from mowerlib.sim.daylight import LIGHTS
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
            if light not in LIGHTS:
                raise ValueError(f"light must be one of {sorted(LIGHTS)}, got {light!r}")
            fixed = FieldStyleConfig(n_textures=1, camera_jitter_m=0.0, camera_jitter_deg=0.0,
                                     occlusion_probability=0.0,
                                     daylight=LIGHTS[light])  # fmt: skip
            self._field = FieldRenderer(geometry_config, fixed, seed=seed)

    def observe(self, pose) -> dict[str, np.ndarray]:
        """The frame at `pose`, as `ControlLoop.step` takes it (a `Sensor`)."""
        return {"frame": self.capture(pose)}

    def capture(self, pose) -> np.ndarray:
        if self.style == "sim":
            image = self._sim.render(*pose)
        else:  # the same scene draws every frame: re-seed the scene's generator
            image = self._field.render(pose, np.random.default_rng([self.scene_seed, 0])).image
        if self.noise > 0:
            image = add_image_noise(image, self.noise, self.rng)
        return image


class TruthReader:
    """Perfect readings from the installed camera's geometry, with optional reading noise and
    dropped detections (the reality model's perfect-readings knobs)."""

    def __init__(self, geometry_config: GeometryConfig, reality: RealityConfig, seed: int) -> None:
        self.geometry = Geometry(geometry_config)
        self.reality = reality
        self.rng = np.random.default_rng([seed, 2])
        cfg = geometry_config
        self.pixel = np.array([2 / cfg.image_width, 2 / cfg.image_height] * 2)

    def observe(self, pose) -> dict[str, np.ndarray]:
        """The readings at `pose`, as `ControlLoop.step` takes them (a `Sensor`)."""
        return {"readings": self.read(pose)}

    def read(self, pose) -> np.ndarray:
        r = self.geometry.marker_centers(np.asarray(pose, dtype=float))[0].copy()
        if self.reality.reading_noise_px > 0:
            r += self.rng.normal(0, self.reality.reading_noise_px, 4) * self.pixel
        if self.reality.drop_probability > 0:
            for m in range(2):
                if self.rng.random() < self.reality.drop_probability:
                    r[2 * m : 2 * m + 2] = np.nan
        return r
