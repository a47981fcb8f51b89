"""The MQTT link between the controller and the mower (paho-mqtt 2.x, MQTT v5, Mosquitto).

- `schema`: topics, versioned JSON messages, strict validation, clamping, replay/stale checks
- `controller`: the controller's client (5 Hz drift-free commands, Last Will, clean stop)
- `node`: the virtual mower node with its watchdog and estop (`mowerlib mower`)
- `drive`: the motor-driver interface and the simulated drive
- `broker`: a secured Mosquitto started from a config written at run time
- `lockstep`: closed-loop trials over MQTT, identical to the in-process runner
- `dock`: the controller against a real camera and mower (`mowerlib dock`)

Modules import paho lazily, so `import mowerlib.mqtt` works without it.
"""

from mowerlib.mqtt.broker import MosquittoBroker, MosquittoNotFound
from mowerlib.mqtt.controller import ControllerClient
from mowerlib.mqtt.drive import MotorDriver, SimulatedDrive, make_simulated_mower
from mowerlib.mqtt.lockstep import LockstepError, LockstepRig, run_closed_loop_mqtt
from mowerlib.mqtt.node import MowerNode, MowerNodeConfig, add_mower_arguments, main_mower
from mowerlib.mqtt.schema import Topics, VelocityLimits
from mowerlib.mqtt.transport import MqttEndpoint, parse_broker

__all__ = [
    "MosquittoBroker",
    "MosquittoNotFound",
    "ControllerClient",
    "MotorDriver",
    "SimulatedDrive",
    "make_simulated_mower",
    "LockstepError",
    "LockstepRig",
    "run_closed_loop_mqtt",
    "MowerNode",
    "MowerNodeConfig",
    "add_mower_arguments",
    "main_mower",
    "Topics",
    "VelocityLimits",
    "MqttEndpoint",
    "parse_broker",
]
