"""mowerlib: vision-only docking of a robot mower (simulator, detector, Double DQN, MQTT).

`import mowerlib` is light (numpy and the standard library): a mower imports
`mowerlib.mqtt` and `mowerlib.reality` without OpenCV, gymnasium, torch or matplotlib.
The gymnasium env `mowerlib/MowerDocking-v0` is registered by `import mowerlib` when
gymnasium is already imported (`import gymnasium as gym; import mowerlib`), and always by
`import mowerlib.sim`.
"""

import sys

from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.registration import ENV_ID, register_envs

if "gymnasium" in sys.modules:
    register_envs()

__version__ = "0.1.0"
__all__ = ["ENV_ID", "Geometry", "GeometryConfig", "__version__", "register_envs"]
