"""Closed-loop trials over MQTT, in lockstep: the same `run_closed_loop`, through a real
broker.

`run_closed_loop(loop, plant, sensor)` in process drives a `SimulatedMower`; here the plant is
a `LockstepPlant`, whose `SimulatedMower` lives in a lockstep mower node on the far side of
Mosquitto, and the controller side only sees what the node reports. Each iteration:

1. the frame is rendered (or the truth read) at the pose of the last state message;
2. the loop decides; its (v, ω) goes out as a command;
3. the node applies it (one `SimulatedMower.apply`) and publishes the new pose.

A stop decision sends a sim `stop` (the node calls `SimulatedMower.stop()`, the commands in
flight run out) and the final state is the outcome. Poses travel as JSON `repr` floats, so
they arrive bit for bit, and the node builds its mower with `make_simulated_mower(pose,
reality, seed)` = `SimulatedMower(pose, reality, 0.2, np.random.default_rng(seed))`: the
in-process run that builds its mower the same way gives the identical `LoopOutcome`
(final pose, steps, reason, missed count and trajectory).

A run is refused, not silently different, if the node stopped the mower by itself mid-trial
(watchdog, estop, a lost controller) or clamped a command.
"""

from __future__ import annotations

import logging
import queue
import time

from mowerlib.control import ControlLoop, LoopOutcome, Sensor, one_sensor, run_closed_loop
from mowerlib.mqtt.broker import MosquittoBroker
from mowerlib.mqtt.controller import ControllerClient
from mowerlib.mqtt.node import MowerNode, MowerNodeConfig
from mowerlib.mqtt.schema import State
from mowerlib.mqtt.transport import MqttEndpoint, parse_broker
from mowerlib.reality import RealityConfig

__all__ = ["LockstepRig", "LockstepPlant", "run_closed_loop_mqtt", "LockstepError"]

log = logging.getLogger(__name__)


class LockstepError(RuntimeError):
    pass


class LockstepRig:
    """A broker, a lockstep mower node and a controller, kept up across many trials.

    - `broker=None`: start a private Mosquitto (`MosquittoBroker`), stopped on close;
      a `MosquittoBroker`: use it (its controller and mower users);
      otherwise give `controller_endpoint` (and `mower_endpoint` when `start_node`).
    - `start_node=False`: a lockstep node is already running (`mowerlib mower --mode
      lockstep --id ID`), e.g. on another machine.

    Lockstep time is virtual, so the rig's own node gets a longer watchdog and max age than
    the realtime defaults (0.5 s, 0.25 s): a loaded machine's pause must not become a stop
    that the in-process run does not have. The fault tests use the realtime defaults.
    """

    def __init__(
        self,
        broker: MosquittoBroker | None = None,
        mower_id: str = "sim",
        controller_endpoint: MqttEndpoint | None = None,
        mower_endpoint: MqttEndpoint | None = None,
        start_node: bool = True,
        watchdog_s: float = 2.0,
        max_age_s: float | None = 1.0,
        timeout_s: float = 10.0,
    ) -> None:
        self._own_broker = broker is None and controller_endpoint is None
        self.broker = MosquittoBroker() if self._own_broker else broker
        if controller_endpoint is None:
            if self.broker is None:
                raise ValueError("give a broker or a controller_endpoint")
            controller_endpoint = self.broker.endpoint("controller", mower_id)
            mower_endpoint = mower_endpoint or self.broker.endpoint("mower", mower_id)
        if start_node and mower_endpoint is None:
            raise ValueError("start_node needs the mower's endpoint (mower_endpoint)")
        self.mower_id = mower_id
        self.controller_endpoint = controller_endpoint
        self.mower_endpoint = mower_endpoint
        self.start_node = start_node
        self.node_config = MowerNodeConfig(mower_id=mower_id, mode="lockstep",
                                           watchdog_s=watchdog_s, max_age_s=max_age_s)  # fmt: skip
        self.timeout_s = timeout_s
        self.node: MowerNode | None = None
        self.controller: ControllerClient | None = None
        self.trial = 0

    @classmethod
    def for_broker(cls, address: str | None, controller_password: str | None = None,
                   mower_password: str | None = None, **options) -> LockstepRig:  # fmt: skip
        """What `evaluate --transport mqtt [--broker HOST:PORT]` needs: no address → a
        private Mosquitto and node; an address → that broker as user `controller`, with
        this process's node (user `mower`) when `mower_password` is given, else an
        external `mowerlib mower --mode lockstep` node."""
        if address is None:
            return cls(**options)
        host, port = parse_broker(address)
        if controller_password is None:
            raise ValueError("an external broker needs the controller's password")
        mower_id = options.get("mower_id", "sim")  # per-mower users: mower-<id>, controller-<id>
        mower = None if mower_password is None else MqttEndpoint(
            host, port, f"mower-{mower_id}", mower_password)  # fmt: skip
        return cls(controller_endpoint=MqttEndpoint(host, port, f"controller-{mower_id}",
                                                    controller_password),
                   mower_endpoint=mower, start_node=mower is not None, **options)  # fmt: skip

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> LockstepRig:
        try:
            if self._own_broker:
                self.broker.start()
            if self.start_node:
                self.node = MowerNode(self.mower_endpoint, self.node_config).start()
            self.controller = ControllerClient(self.controller_endpoint, self.mower_id).connect()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.controller is not None:
            self.controller.close()
            self.controller = None
        if self.node is not None:
            self.node.close()
            self.node = None
        if self._own_broker and self.broker is not None:
            self.broker.close()

    # ------------------------------------------------------------------ one trial
    def run(
        self,
        loop: ControlLoop,
        start_pose: tuple[float, float, float],
        reality: RealityConfig,
        seed,
        sensor: Sensor | None = None,
        *,
        camera: Sensor | None = None,
        truth: Sensor | None = None,
    ) -> LoopOutcome:
        """One closed-loop trial from `start_pose` (X m, Y m, θ rad) with a mower built as
        `make_simulated_mower(start_pose, reality, seed)`: `run_closed_loop` with this rig's
        remote mower as the plant (`camera=` / `truth=` name the sensor as there)."""
        sensor = one_sensor(sensor, camera, truth)
        return run_closed_loop(loop, self.plant(start_pose, reality, seed), sensor)

    def plant(self, start_pose, reality: RealityConfig, seed,
              world: dict | None = None) -> LockstepPlant:  # fmt: skip
        """A new trial's remote mower at `start_pose`: the kinematic one, or with `world`
        the MuJoCo world's (`mowerlib.world.mujoco.remote`; its states carry the body)."""
        if self.controller is None:
            raise RuntimeError("use the rig as a context manager: with LockstepRig() as rig")
        self.trial += 1
        return LockstepPlant(self, self.trial, start_pose, reality, seed, world)

    def _wait(self, trial: int, event: str, trajectory: list | None = None) -> State:
        """The next state of `trial` with `event`; "step" states on the way extend
        `trajectory` (one per simulation step, drained in-flight commands included)."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            remaining = deadline - time.monotonic()
            try:
                state = self.controller.states.get(timeout=max(remaining, 0.0))
            except queue.Empty:
                raise TimeoutError(
                    f"no '{event}' state from mower {self.mower_id} for trial {trial} within "
                    f"{self.timeout_s} s; is a lockstep node running? (its counts so far: "
                    f"{self.controller.last_state and self.controller.last_state.rejected})"
                ) from None
            if state.trial != trial or state.mode != "lockstep":
                continue  # a previous trial's late state, or another node
            if state.event == "step" and trajectory is not None:
                if state.step != len(trajectory):
                    raise LockstepError(f"trial {trial}: state step {state.step} arrived, "
                                        f"expected {len(trajectory)}")  # fmt: skip
                trajectory.append(state.pose)
            if state.event == "stop" and (event != "stop" or state.stop_reason != "sim_stop"):
                raise LockstepError(
                    f"trial {trial}: the mower stopped by itself ({state.stop_reason}); the "
                    "run is no longer the in-process one"
                )
            if state.event == event:
                return state


class LockstepPlant:
    """The rig's remote mower as the closed loop's plant (`mowerlib.control.Plant`): its pose
    and trajectory are those the lockstep node reports."""

    def __init__(self, rig: LockstepRig, trial: int, start_pose, reality, seed,
                 world: dict | None = None) -> None:  # fmt: skip
        self.rig = rig
        self.trial = trial
        rig.controller.sim_reset(trial, start_pose, seed, reality, world)
        state = rig._wait(trial, "reset")
        self.pose, self.body = state.pose, state.body  # body: a MuJoCo mower's qpos
        self.trajectory = [state.pose]
        self.clamped = state.clamped

    def apply(self, v: float, omega: float) -> tuple[float, float, float]:
        if self.rig.controller.send(v, omega) is None:
            raise LockstepError("the controller lost the broker mid-trial")
        state = self.rig._wait(self.trial, "step", self.trajectory)
        if state.clamped != self.clamped:
            raise LockstepError(
                f"the mower clamped ({v}, {omega}) to its limits: the run is no longer the "
                "in-process one; widen the node's VelocityLimits"
            )
        self.pose, self.body = state.pose, state.body
        return self.pose

    def stop(self) -> tuple[float, float, float]:
        """A sim stop: the node's `SimulatedMower.stop()` drains the commands in flight."""
        self.rig.controller.sim_stop(self.trial)
        state = self.rig._wait(self.trial, "stop", self.trajectory)
        self.pose, self.body = state.pose, state.body
        return self.pose


def run_closed_loop_mqtt(
    loop: ControlLoop,
    start_pose: tuple[float, float, float],
    reality: RealityConfig,
    seed,
    sensor: Sensor | None = None,
    rig: LockstepRig | None = None,
    **rig_options,
) -> LoopOutcome:
    """`run_closed_loop` over MQTT: the same outcome as
    `run_closed_loop(loop, make_simulated_mower(start_pose, reality, seed), sensor)`.

    With no `rig`, a private one (own Mosquitto, own lockstep node; `rig_options` go to
    `LockstepRig`) is started and stopped around this one trial; for many trials keep one
    `LockstepRig` open and call its `run`.
    """
    if rig is not None:
        return rig.run(loop, start_pose, reality, seed, sensor)
    with LockstepRig(**rig_options) as own:
        return own.run(loop, start_pose, reality, seed, sensor)
