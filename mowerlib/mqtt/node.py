"""The virtual mower node (`mowerlib mower`): plays the Raspberry Pi on the mower and the mower.

It subscribes to `cmd`, `estop`, `sim` and the controller's status; validates every message
(`mowerlib.mqtt.schema`); applies accepted commands to a `MotorDriver`; and publishes its
state. Fail-safe rules, each a stop (v = ω = 0) with a reason in the state and the log:

- `watchdog`: no valid command for `watchdog_s` (0.5 s), checked on the node's own timer;
- `controller_offline`: the controller's status turned `offline` (its Last Will after a
  crash, or a clean exit);
- `broker_lost`: the connection to the broker dropped;
- `estop`: a message on the estop topic — a valid `stop`, and also any invalid one (when in
  doubt, stop) — latches a stop until a valid, fresh `release`; commands meanwhile are
  rejected as `estop_latched`;
- `drive_error`: the driver raised (the exception is logged, the node carries on).

Every rejected message is counted by reason and logged with it; the counts ride in each
state message. The node starts stopped and moves only on a fresh, valid command.

Modes: `lockstep` — one simulation step per accepted command and a state after each (fast,
deterministic trials; see `mowerlib.mqtt.lockstep`); `realtime` — the wall clock, physics
at 5 Hz on a drift-free timer, a state per physics step.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import secrets
import signal
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field

from mowerlib.mqtt import schema
from mowerlib.mqtt.drive import DT_S, MotorDriver, SimulatedDrive, make_simulated_mower
from mowerlib.mqtt.schema import Rejected, Topics, VelocityLimits
from mowerlib.mqtt.transport import (
    MqttEndpoint,
    Ticker,
    connect,
    guarded,
    new_client,
    parse_broker,
    read_password,
)
from mowerlib.reality import RealityConfig, load_reality

__all__ = [
    "MowerNodeConfig",
    "MowerNode",
    "NodeEvent",
    "MODES",
    "run_mower_node",
    "add_mower_arguments",
    "main_mower",
]

log = logging.getLogger(__name__)
MODES = ("lockstep", "realtime")


@dataclass(frozen=True)
class MowerNodeConfig:
    """How the node behaves; the defaults are the fail-safe ones the tests check."""

    mower_id: str = "mower1"
    mode: str = "realtime"  # "lockstep" or "realtime"
    watchdog_s: float = 0.5  # stop when no valid command for this long
    watchdog_poll_s: float = 0.02  # the watchdog timer's period
    dt_s: float = DT_S  # physics step
    max_age_s: float | None = 0.25  # older commands are stale; None: clocks not comparable
    future_tolerance_s: float = 0.05
    max_payload_bytes: int = schema.MAX_PAYLOAD_BYTES
    limits: VelocityLimits = field(default_factory=VelocityLimits)
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # X m, Y m, θ rad
    reality: RealityConfig = field(default_factory=RealityConfig)
    seed: int | list[int] = 0

    def __post_init__(self) -> None:
        schema.check_mower_id(self.mower_id)
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not self.watchdog_s > 0:
            raise ValueError(f"watchdog_s must be > 0, got {self.watchdog_s}")


@dataclass(frozen=True)
class NodeEvent:
    """One thing the node did, for logs and tests."""

    wall_time: float
    kind: str  # "apply", "reject", "stop", "reset", "estop", "release"
    reason: str = ""
    v: float = 0.0
    omega: float = 0.0
    session: str = ""
    seq: int = -1
    sent_at: float = 0.0
    topic: str = ""


class MowerNode:
    """The node; `start()` connects and starts its timers, `close()` stops cleanly."""

    def __init__(self, endpoint: MqttEndpoint, config: MowerNodeConfig | None = None,
                 drive: MotorDriver | None = None) -> None:  # fmt: skip
        self.endpoint = endpoint
        self.config = config or MowerNodeConfig()
        cfg = self.config
        self.topics = Topics(cfg.mower_id)
        self.client_id = f"mower-{cfg.mower_id}-{secrets.token_hex(3)}"[:32]
        self.validator = schema.CommandValidator(
            cfg.limits, cfg.max_age_s, cfg.future_tolerance_s, cfg.max_payload_bytes
        )
        if drive is None:
            mower = make_simulated_mower(cfg.start_pose, cfg.reality, cfg.seed, cfg.dt_s)
            drive = SimulatedDrive(mower, lockstep=cfg.mode == "lockstep")
        if not isinstance(drive, MotorDriver):
            raise TypeError(f"drive must have set_velocity(v, ω) and stop(); got {drive!r}")
        self.drive = drive
        self.lock = threading.RLock()
        self.accepted = 0
        self.clamped = 0
        self.rejected: Counter[str] = Counter()
        self.events: deque[NodeEvent] = deque(maxlen=20000)
        self.callback_errors: list[Exception] = []
        self.stopped = True
        self.stop_reason = "start"
        self.estop = False
        self.trial = -1
        self.applied = ("", -1, 0.0)  # session, seq, sent_at of the last applied command
        self.last_valid = -math.inf  # monotonic time of the last applied command
        self.state_seq = 0
        self._published_steps = 1
        self.connected = threading.Event()
        self._halt = threading.Event()
        self._threads: list[threading.Thread] = []
        self.client = None

    # ------------------------------------------------------------------ lifecycle
    def start(self, wait_s: float | None = 5.0) -> MowerNode:
        offline = self._status("offline")
        self.client = new_client(self.endpoint, self.client_id, (self.topics.status_mower, offline))
        self.client.on_connect = guarded(self._on_connect, "mower", self.callback_errors)
        self.client.on_disconnect = guarded(self._on_disconnect, "mower", self.callback_errors)
        self.client.on_message = guarded(self._on_message, "mower", self.callback_errors)
        connect(self.client, self.endpoint)
        self._spawn(self._watchdog_loop, "watchdog")
        if self.config.mode == "realtime" and hasattr(self.drive, "advance"):
            self._spawn(self._physics_loop, "physics")
        if wait_s is not None and not self.connected.wait(wait_s):
            self.close()
            raise TimeoutError(f"mower node could not connect to {self.endpoint} in {wait_s} s")
        return self

    def _spawn(self, target, name: str) -> None:
        thread = threading.Thread(target=target, name=f"{self.client_id}-{name}", daemon=True)
        thread.start()
        self._threads.append(thread)

    def close(self) -> None:
        """Stop the drive, say offline, disconnect."""
        self._halt.set()
        with self.lock:
            if not self.stopped:
                self._stop("shutdown")
        for thread in self._threads:
            thread.join(2.0)
        if self.client is not None:
            with contextlib.suppress(RuntimeError, ValueError):  # the broker may be gone
                if self.connected.is_set():
                    info = self.client.publish(self.topics.status_mower, self._status("offline"),
                                               qos=1, retain=True)  # fmt: skip
                    info.wait_for_publish(1.0)
            self.client.disconnect()
            self.client.loop_stop()
            self.client = None

    def __enter__(self) -> MowerNode:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ paho callbacks
    def _on_connect(self, client, userdata, flags, reason_code, properties) -> None:
        if reason_code.is_failure:
            log.error("mower %s: broker refused the connection: %s", self.config.mower_id,
                      reason_code)  # fmt: skip
            return
        t = self.topics
        client.subscribe([(t.cmd, 0), (t.estop, 1), (t.sim, 1), (t.status_controller, 1)])
        client.publish(t.status_mower, self._status("online"), qos=1, retain=True)
        log.info("mower %s: connected to %s:%s", self.config.mower_id, self.endpoint.host,
                 self.endpoint.port)  # fmt: skip
        self.connected.set()

    def _on_disconnect(self, client, userdata, flags, reason_code, properties) -> None:
        self.connected.clear()
        log.warning("mower %s: lost the broker (%s)", self.config.mower_id, reason_code)
        with self.lock:
            if not self.stopped:
                self._stop("broker_lost")

    def _on_message(self, client, userdata, message) -> None:
        t = self.topics
        handler = {t.cmd: self._on_command, t.estop: self._on_estop, t.sim: self._on_sim,
                   t.status_controller: self._on_controller_status}.get(message.topic)  # fmt: skip
        if handler is not None:
            with self.lock:
                handler(message.payload, message.topic)

    # ------------------------------------------------------------------ handlers (locked)
    def _reject(self, exc: Rejected, topic: str) -> None:
        self.rejected[exc.reason] += 1
        self.events.append(NodeEvent(time.time(), "reject", exc.reason, topic=topic))
        log.warning("mower %s: rejected message on %s: %s (%s)", self.config.mower_id, topic,
                    exc.reason, exc.detail)  # fmt: skip

    def _on_command(self, payload: bytes, topic: str) -> None:
        try:
            ok = self.validator.validate(payload)
            if self.estop:
                raise Rejected("estop_latched", "release the estop first")
        except Rejected as exc:
            self._reject(exc, topic)
            return
        cmd = ok.command
        self.accepted += 1
        if ok.clamped:
            self.clamped += 1
            log.warning(
                "mower %s: clamped command seq %d from (%r, %r) to (%r, %r)",
                self.config.mower_id,
                cmd.seq,
                cmd.v,
                cmd.omega,
                ok.v,
                ok.omega,
            )
        try:
            self.drive.set_velocity(ok.v, ok.omega)
        except Exception:
            self._stop("drive_error", force=True)
            raise
        self.stopped = False
        self.stop_reason = ""
        self.last_valid = time.monotonic()
        self.applied = (cmd.session, cmd.seq, cmd.sent_at)
        self.events.append(
            NodeEvent(
                time.time(),
                "apply",
                "clamped" if ok.clamped else "",
                ok.v,
                ok.omega,
                cmd.session,
                cmd.seq,
                cmd.sent_at,
                topic,
            )
        )
        if self.config.mode == "lockstep":
            self._publish_steps()

    def _on_estop(self, payload: bytes, topic: str) -> None:
        if not payload:  # clearing a retained estop message: nothing to do
            return
        try:
            msg = schema.parse_estop(payload, self.config.max_payload_bytes)
            if msg.action == "release":
                self.validator.check_age(msg.sent_at)
        except Rejected as exc:
            self._reject(exc, topic)
            msg = None  # an unreadable estop still stops the mower
        if msg is not None and msg.action == "release":
            if self.estop:
                self.estop = False
                self.events.append(NodeEvent(time.time(), "release", topic=topic))
                log.warning("mower %s: estop released (stays stopped until a command)",
                            self.config.mower_id)  # fmt: skip
                self._publish_state("stop")
            return
        self.estop = True
        self.events.append(NodeEvent(time.time(), "estop", topic=topic))
        log.warning("mower %s: ESTOP latched", self.config.mower_id)
        self._stop("estop", force=True)

    def _on_sim(self, payload: bytes, topic: str) -> None:
        try:
            msg = schema.parse_sim(payload, self.config.max_payload_bytes)
            self.validator.check_age(msg.sent_at)
            if not isinstance(self.drive, SimulatedDrive):
                raise Rejected("bad_value", "this node drives real motors, not a simulation")
        except Rejected as exc:
            self._reject(exc, topic)
            return
        if isinstance(msg, schema.SimReset):
            mower = make_simulated_mower(msg.pose, msg.reality, msg.seed, self.config.dt_s)
            self.drive.reset(mower)
            self.trial = msg.trial
            self.stopped, self.stop_reason = True, "reset"
            self._published_steps = len(self.drive.trajectory)
            self.events.append(NodeEvent(time.time(), "reset", topic=topic))
            self._publish_state("reset")
        else:
            self._stop("sim_stop", force=True)

    def _on_controller_status(self, payload: bytes, topic: str) -> None:
        if not payload:
            return
        try:
            status = schema.parse_status(payload, self.config.max_payload_bytes)
        except Rejected as exc:
            self._reject(exc, topic)
            return
        if status.status == "offline" and not self.stopped:
            log.warning("mower %s: controller %s is offline", self.config.mower_id,
                        status.client)  # fmt: skip
            self._stop("controller_offline")

    # ------------------------------------------------------------------ stopping, timers
    def _stop(self, reason: str, force: bool = False) -> None:
        """Zero velocity now. Call with the lock held. `force`: even if already stopped."""
        if self.stopped and not force:
            return
        try:
            self.drive.stop()
        except Exception:
            log.exception("mower %s: the drive's stop() raised", self.config.mower_id)
        self.stopped = True
        self.stop_reason = reason
        self.events.append(NodeEvent(time.time(), "stop", reason))
        level = logging.INFO if reason in ("sim_stop", "shutdown") else logging.WARNING
        log.log(level, "mower %s: stopped (%s)", self.config.mower_id, reason)
        if self.config.mode == "lockstep":
            self._publish_steps()
        self._publish_state("stop")

    def _watchdog_loop(self) -> None:
        while not self._halt.wait(self.config.watchdog_poll_s):
            try:
                with self.lock:
                    quiet = time.monotonic() - self.last_valid
                    if not self.stopped and quiet > self.config.watchdog_s:
                        self._stop("watchdog")
            except Exception:  # the watchdog must outlive any error
                log.exception("mower %s: watchdog iteration failed", self.config.mower_id)

    def _physics_loop(self) -> None:
        ticker = Ticker(self.config.dt_s)
        while ticker.wait(self._halt) is not None:
            try:
                with self.lock:
                    self.drive.advance()
                    self._publish_steps(event="tick")
            except Exception:
                log.exception("mower %s: physics step failed", self.config.mower_id)

    # ------------------------------------------------------------------ publishing
    def _status(self, status: str) -> bytes:
        return schema.encode(schema.Status("mower", status, self.client_id, time.time()))

    def _publish_steps(self, event: str = "step") -> None:
        """One state per simulation step not yet reported."""
        trajectory = getattr(self.drive, "trajectory", None)
        if trajectory is None:
            self._publish_state(event)
            return
        for step in range(self._published_steps, len(trajectory)):
            self._publish_state(event, step, trajectory[step])
        self._published_steps = len(trajectory)

    def _publish_state(self, event: str, step: int | None = None, pose=None) -> None:
        trajectory = getattr(self.drive, "trajectory", None)
        if step is None:
            step = len(trajectory) - 1 if trajectory is not None else 0
            pose = trajectory[-1] if trajectory is not None else None
        held = getattr(self.drive, "command", (0.0, 0.0))
        session, seq, sent_at = self.applied
        state = schema.State(
            self.config.mower_id, self.state_seq, time.time(), self.config.mode, event,
            self.trial, step, pose, held[0], held[1], self.stopped, self.stop_reason,
            self.estop, session, seq, sent_at, self.accepted, self.clamped, dict(self.rejected),
        )  # fmt: skip
        self.state_seq += 1
        if self.client is not None and self.connected.is_set():
            self.client.publish(self.topics.state, schema.encode(state), qos=0)

    # ------------------------------------------------------------------ inspection
    def history(self, kind: str | None = None, after: float = -math.inf) -> list[NodeEvent]:
        """A copy of the recorded events (of one `kind`, later than wall time `after`)."""
        with self.lock:
            events = list(self.events)
        return [e for e in events if (kind is None or e.kind == kind) and e.wall_time > after]

    def counts(self) -> dict:
        with self.lock:
            return {"accepted": self.accepted, "clamped": self.clamped,
                    "rejected": dict(self.rejected)}  # fmt: skip


# ---------------------------------------------------------------------- entry points
def run_mower_node(config: MowerNodeConfig, endpoint: MqttEndpoint,
                   duration_s: float | None = None) -> dict:  # fmt: skip
    """Run a node until SIGINT/SIGTERM (or `duration_s`); returns its counts."""
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    node = MowerNode(endpoint, config)
    node.start(wait_s=None)  # keeps retrying if the broker is not up yet
    try:
        stop.wait(duration_s)
    finally:
        node.close()
    return node.counts()


def add_mower_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `mowerlib mower`."""
    parser.add_argument("--broker", required=True, help="HOST:PORT of the MQTT broker")
    parser.add_argument("--id", default="mower1", help="mower id: topics mower/<id>/...")
    parser.add_argument(
        "--mode",
        choices=MODES,
        default="realtime",
        help="lockstep: one step per command; realtime: 5 Hz wall clock",
    )
    parser.add_argument("--user", default="mower", help="MQTT user name")
    parser.add_argument(
        "--password",
        default=None,
        help="MQTT password (visible in ps; prefer --password-file or $MOWERLIB_MQTT_PASSWORD)",
    )
    parser.add_argument("--password-file", default=None)
    parser.add_argument(
        "--watchdog",
        type=float,
        default=0.5,
        help="seconds without a valid command before the mower stops",
    )
    parser.add_argument(
        "--max-age",
        type=float,
        default=0.25,
        help="commands older than this (s) are rejected as stale",
    )
    parser.add_argument(
        "--no-age-check",
        action="store_true",
        help="the controller's clock is not synchronised with this one",
    )
    parser.add_argument("--v-min", type=float, default=VelocityLimits.v_min_m_s)
    parser.add_argument("--v-max", type=float, default=VelocityLimits.v_max_m_s)
    parser.add_argument("--omega-max", type=float, default=VelocityLimits.omega_max_rad_s)
    parser.add_argument(
        "--reality",
        default="default",
        help="reality model of the virtual mower: ideal, default or a JSON file",
    )
    parser.add_argument(
        "--start-pose",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("X_M", "Y_M", "THETA_DEG"),
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="exit after this many seconds (default: until Ctrl-C)",
    )
    parser.add_argument("--log-level", default="INFO")


def main_mower(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level.upper(),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")  # fmt: skip
    host, port = parse_broker(args.broker)
    endpoint = MqttEndpoint(host, port, args.user, read_password(args.password, args.password_file))
    x, y, theta_deg = args.start_pose
    config = MowerNodeConfig(
        mower_id=args.id, mode=args.mode, watchdog_s=args.watchdog,
        max_age_s=None if args.no_age_check else args.max_age,
        limits=VelocityLimits(args.v_min, args.v_max, args.omega_max),
        start_pose=(x, y, math.radians(theta_deg)), reality=load_reality(args.reality),
        seed=args.seed,
    )  # fmt: skip
    counts = run_mower_node(config, endpoint, args.duration)
    print(f"mower {args.id}: accepted {counts['accepted']}, clamped {counts['clamped']}, "
          f"rejected {counts['rejected']}")  # fmt: skip
    return 0


if __name__ == "__main__":  # python -m mowerlib.mqtt.node ... (before the CLI wires it)
    _parser = argparse.ArgumentParser(prog="mowerlib mower", description=__doc__.split("\n")[0])
    add_mower_arguments(_parser)
    raise SystemExit(main_mower(_parser.parse_args()))
