"""What both ends share: where the broker is, a configured paho client, guarded callbacks,
and the drift-free 5 Hz schedule."""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "MqttEndpoint",
    "parse_broker",
    "read_password",
    "new_client",
    "connect",
    "guarded",
    "Tick",
    "Ticker",
    "PASSWORD_ENV",
]

log = logging.getLogger(__name__)

PASSWORD_ENV = "MOWERLIB_MQTT_PASSWORD"
KEEPALIVE_S = 5  # the broker drops a silent client after 1.5× this (then its Will fires)
RECONNECT_MIN_S = 0.1  # the backoff doubles from this ...
RECONNECT_MAX_S = 1.0  # ... up to this: short, so a restarted broker is found within ~1 s


@dataclass(frozen=True)
class MqttEndpoint:
    """A broker address and the credentials of one user."""

    host: str
    port: int
    username: str
    password: str

    def __repr__(self) -> str:  # never print the password
        return f"MqttEndpoint({self.host}:{self.port}, user={self.username!r})"


def parse_broker(text: str) -> tuple[str, int]:
    """`HOST:PORT` (or `HOST`, port 1883) → (host, port)."""
    host, _, port = text.rpartition(":")
    if not host:
        host, port = text, "1883"
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--broker must be HOST:PORT with a port 1–65535, got {text!r}")
    return host, int(port)


def read_password(password: str | None, password_file: str | None) -> str:
    """--password, else --password-file, else $MOWERLIB_MQTT_PASSWORD."""
    if password is not None:
        return password
    if password_file is not None:
        return Path(password_file).read_text().strip()
    if PASSWORD_ENV in os.environ:
        return os.environ[PASSWORD_ENV]
    raise ValueError(f"give --password, --password-file or set ${PASSWORD_ENV}")


def guarded(fn: Callable, name: str, errors: list | None = None) -> Callable:
    """Wrap a paho callback: an exception is logged (and appended to `errors`), never raised
    — one escaping a callback ends paho's network thread without a word."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            log.exception("%s callback %s raised; the MQTT client carries on", name, fn.__name__)
            if errors is not None:
                errors.append(exc)
            return None

    return wrapper


def new_client(endpoint: MqttEndpoint, client_id: str, will: tuple[str, bytes] | None = None):
    """A paho 2.x MQTT v5 client with credentials, a retained Last Will and a short bounded
    reconnect backoff. Connect it with `client.connect_async` + `client.loop_start()`."""
    try:
        import paho.mqtt.client as mqtt
    except ImportError:  # pragma: no cover - depends on the install
        raise ImportError(
            "the MQTT link needs paho-mqtt 2.x: pip install 'paho-mqtt>=2.0' "
            "(or pip install -e '.[mqtt]')"
        ) from None
    client = mqtt.Client(
        callback_api_version=mqtt.CallbackAPIVersion.VERSION2,
        client_id=client_id,
        protocol=mqtt.MQTTv5,
    )
    client.username_pw_set(endpoint.username, endpoint.password)
    if will is not None:
        client.will_set(will[0], will[1], qos=1, retain=True)
    client.reconnect_delay_set(min_delay=RECONNECT_MIN_S, max_delay=RECONNECT_MAX_S)
    client.on_socket_open = guarded(_no_delay, "mqtt")
    return client


def _no_delay(client, userdata, sock) -> None:
    """TCP_NODELAY on the client's socket (paho leaves Nagle on): without it a command
    can wait up to 40 ms for the broker's delayed ACK of the previous one."""
    with contextlib.suppress(OSError, AttributeError):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


def connect(client, endpoint: MqttEndpoint) -> None:
    """Start connecting in paho's own thread (which also reconnects after a loss)."""
    # clean_start=True on every connect: no broker-side session, so nothing queued while we
    # were away is delivered after a reconnect
    client.connect_async(endpoint.host, endpoint.port, keepalive=KEEPALIVE_S, clean_start=True)
    client.loop_start()


@dataclass(frozen=True)
class Tick:
    index: int  # k: the tick's number
    deadline: float  # t0 + k·period on the monotonic clock
    wall_time: float  # the same instant on the wall clock (the command's sent_at)
    late_s: float  # how long after its deadline the tick ran


class Ticker:
    """Deadlines t0 + k·period: the schedule never drifts, whatever each tick costs.

    A tick that runs late keeps its scheduled time stamp. After a stall (the process was
    stopped, a long pause) the missed ticks run back to back with their old stamps, and the
    mower rejects the ones older than its max age as stale: the receiver, not the sender,
    decides what is too old.
    """

    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time) -> None:  # fmt: skip
        if period_s <= 0:
            raise ValueError(f"period must be > 0 s, got {period_s}")
        self.period = period_s
        self.clock = clock
        self.t0 = clock()
        self.wall0 = wall()
        self.k = 0

    def wait(self, stop: threading.Event | None = None) -> Tick | None:
        """Sleep until the next deadline; None if `stop` was set meanwhile."""
        self.k += 1
        deadline = self.t0 + self.k * self.period  # next deadline += period, no accumulation
        remaining = deadline - self.clock()
        if remaining > 0:
            if stop is not None:
                if stop.wait(remaining):
                    return None
            else:
                time.sleep(remaining)
        elif stop is not None and stop.is_set():
            return None
        return Tick(self.k, deadline, self.wall0 + (deadline - self.t0), self.clock() - deadline)
