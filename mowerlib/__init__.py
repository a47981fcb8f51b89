"""mowerlib: vision-only docking of a robot mower (simulator, detector, Double DQN, MQTT).

Importing the package registers the gymnasium env `mowerlib/MowerDocking-v0`.
"""

from mowerlib import sim  # noqa: F401  (registers the env)
from mowerlib.geometry import Geometry, GeometryConfig

__version__ = "0.1.0"
__all__ = ["Geometry", "GeometryConfig", "__version__"]
