"""The light of a whole day for field-style frames: noon, low sun, dusk.

A mower comes home at dusk as often as at noon, so the detectors are trained on frames lit
at every sun elevation, from civil twilight (the sun 6° below the horizon) to a summer noon.
What the elevation e changes, in the simple terms a camera with auto-exposure sees it:

- exposure: the scene's illuminance is a diffuse sky term plus the direct sun, ~ sin(e); the
  camera's auto-exposure holds the image at its usual brightness down to a low sun, then runs
  out of range (`EXPOSURE_FULL_ELEVATION_DEG`), and the frame darkens towards twilight;
- colour: a low sun is warm (more red, less blue: the light's colour temperature falls from
  about 5500 K at noon to about 2500 K at sunset), twilight turns bluish;
- sensor noise: the gain that makes up for the missing light multiplies the noise;
- shadows: cast shadows are harder at a high sun, longer and softer at a low one, and gone
  once the sun has set.

`DaylightConfig` gives the range of elevations and how often the dusk band is drawn;
`WHOLE_DAY` is the default of the training datasets, `DAYTIME` that of the evaluation's
camera (Table I keeps its daylight conditions), `DUSK` a test set of dusk and low sun only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DaylightConfig", "Light", "WHOLE_DAY", "DAYTIME", "DUSK", "LIGHTS", "draw_light"]

EXPOSURE_FULL_ELEVATION_DEG = 8.0  # auto-exposure keeps up down to this sun elevation
TWILIGHT_END_DEG = -6.0  # civil twilight ends: exposure at its floor
EXPOSURE_FLOOR = 0.12  # the darkest frame, relative to a well-exposed one
DUSK_BAND_DEG = (-6.0, 10.0)  # dusk and low sun


@dataclass(frozen=True)
class DaylightConfig:
    """Sun elevations (degrees) to draw from: with probability `dusk_share` uniformly in the
    dusk band (clipped to the range), otherwise uniformly over the range."""

    elevation_deg: tuple[float, float] = (-6.0, 65.0)
    dusk_share: float = 0.3

    def __post_init__(self) -> None:
        low, high = self.elevation_deg
        if not -6.0 <= low <= high <= 90.0:
            raise ValueError(f"elevation_deg must satisfy -6 <= low <= high <= 90, got "
                             f"{self.elevation_deg}")  # fmt: skip
        if not 0.0 <= self.dusk_share <= 1.0:
            raise ValueError(f"dusk_share must be in [0, 1], got {self.dusk_share}")


WHOLE_DAY = DaylightConfig()
DAYTIME = DaylightConfig(elevation_deg=(20.0, 65.0), dusk_share=0.0)
DUSK = DaylightConfig(elevation_deg=DUSK_BAND_DEG, dusk_share=1.0)
LIGHTS = {"whole-day": WHOLE_DAY, "daytime": DAYTIME, "dusk": DUSK}


@dataclass(frozen=True)
class Light:
    """The light of one frame (or one trial's scene)."""

    elevation_deg: float
    exposure: float  # multiplies the image (1: well exposed)
    tint: tuple[float, float, float]  # per RGB channel
    noise_gain: float  # multiplies the sensor noise
    shadow_strength: float  # multiplies how dark a cast shadow is (0: no shadows)

    @classmethod
    def at(cls, elevation_deg: float) -> Light:
        e = float(elevation_deg)
        if e >= EXPOSURE_FULL_ELEVATION_DEG:
            exposure = 1.0
        else:  # log-linear from full exposure down to the floor at the end of twilight
            t = (EXPOSURE_FULL_ELEVATION_DEG - e) / (EXPOSURE_FULL_ELEVATION_DEG - TWILIGHT_END_DEG)
            exposure = math.exp(min(t, 1.0) * math.log(EXPOSURE_FLOOR))
        warm = max(0.0, 1.0 - max(e, 0.0) / 20.0)  # 1 at sunset, 0 from 20° up
        blue = max(0.0, min(1.0, -e / 6.0))  # twilight's blue hour
        tint = (1.0 + 0.18 * warm - 0.12 * blue, 1.0 - 0.03 * warm - 0.02 * blue,
                1.0 - 0.30 * warm + 0.15 * blue)  # fmt: skip
        shadow = 0.0 if e <= 0 else min(1.0, 0.35 + e / 30.0)
        return cls(e, exposure, tint, 1.0 / math.sqrt(exposure), shadow)

    def apply(self, image: np.ndarray) -> np.ndarray:
        """The image (float, 0–255 scale, H×W×3) as this light shows it."""
        return image * (self.exposure * np.asarray(self.tint, dtype=np.float32))


def draw_light(rng: np.random.Generator, config: DaylightConfig = WHOLE_DAY) -> Light:
    """One sun elevation from `config`, and the light it gives."""
    low, high = config.elevation_deg
    dusk_low, dusk_high = max(low, DUSK_BAND_DEG[0]), min(high, DUSK_BAND_DEG[1])
    if dusk_low < dusk_high and rng.random() < config.dusk_share:
        return Light.at(rng.uniform(dusk_low, dusk_high))
    return Light.at(rng.uniform(low, high))
