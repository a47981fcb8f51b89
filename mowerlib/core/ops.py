"""The few elementwise operations the docking core needs, for arrays and for Python floats.

Every core function is written once against an `ops` namespace: `ARRAY` (numpy, any batch
shape) for the vector env, the pose estimate and the replay buffer, and `SCALAR` (the
`math` module and builtins) for the single env, the reality model's plant and the control
loop's prediction, where one pose at a time through numpy would cost more than the
arithmetic (a one-env numpy step runs at ~14k steps/s, the same step on floats at ~120k).
Both give the same numbers: the same operations in the same order.
"""

from __future__ import annotations

import math
import operator
from types import SimpleNamespace

import numpy as np

__all__ = ["ARRAY", "SCALAR"]

SINC_SERIES_BELOW = 1e-9  # |x| under which sin(x)/x is its series 1 − x²/6


def _sinc_scalar(x: float) -> float:
    """sin(x)/x (unnormalized), 1 at 0."""
    return math.sin(x) / x if abs(x) > SINC_SERIES_BELOW else 1.0 - x * x / 6


def _clip_reading_scalar(reading: tuple) -> tuple:
    return tuple(-1.0 if r < -1.0 else 1.0 if r > 1.0 else r for r in reading)


ARRAY = SimpleNamespace(
    sin=np.sin,
    cos=np.cos,
    sinc=lambda x: np.sinc(x / np.pi),  # numpy's sinc is the normalized sin(πx)/(πx)
    maximum=np.maximum,
    min4=lambda a, b, c, d: np.minimum(np.minimum(a, b), np.minimum(c, d)),
    max4=lambda a, b, c, d: np.maximum(np.maximum(a, b), np.maximum(c, d)),
    logical_not=np.logical_not,
    clip_reading=lambda rows: np.clip(np.stack(rows), -1.0, 1.0),  # (4, N)
)
SCALAR = SimpleNamespace(
    sin=math.sin,
    cos=math.cos,
    sinc=_sinc_scalar,
    maximum=max,
    min4=min,
    max4=max,
    logical_not=operator.not_,
    clip_reading=_clip_reading_scalar,  # a tuple of 4 floats
)
