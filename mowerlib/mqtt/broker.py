"""A secured Mosquitto for tests, benchmarks and `evaluate --transport mqtt`.

Like Mosquitto's own `test/mosq_test.py`, the broker's config is written at run time in a
temporary folder: one listener on 127.0.0.1 at a free port, no anonymous clients, a password
file made with `mosquitto_passwd -b`, an ACL, a packet size limit and no persistence. The
broker logs at debug level to a file, so denied publishes can be counted afterwards.

The ACL, for every mower id (`+`):

| user | may write | may read |
|---|---|---|
| controller | cmd, sim, estop, status/controller | state, status/# |
| mower | state, status/mower | cmd, sim, estop, status/# |
| observer | — | mower/# |

`stop()` then `start()` brings the broker back on the same port (the outage test).
"""

from __future__ import annotations

import getpass
import re
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections import Counter
from pathlib import Path

from mowerlib.mqtt.transport import MqttEndpoint

__all__ = ["MosquittoBroker", "MosquittoNotFound", "find_mosquitto", "ROLES"]

ROLES = ("controller", "mower", "observer")
APT_HINT = "install it with: apt-get install -y mosquitto mosquitto-clients"
MAX_PACKET_BYTES = 8192  # the broker drops anything larger; the mower's own limit is lower

ACL = """\
user controller
topic write mower/+/cmd
topic write mower/+/sim
topic write mower/+/estop
topic write mower/+/status/controller
topic read mower/+/state
topic read mower/+/status/#

user mower
topic read mower/+/cmd
topic read mower/+/sim
topic read mower/+/estop
topic read mower/+/status/#
topic write mower/+/state
topic write mower/+/status/mower

user observer
topic read mower/#
"""

_DENIED_RE = re.compile(r"Denied PUBLISH from (\S+) \(d\d, q\d, r\d, m\d+, '([^']*)'")
_NOT_AUTH_RE = re.compile(r"Client (\S+) disconnected, not authori[sz]ed")
_CONNECTED_RE = re.compile(r"New client connected from \S+ as (\S+) \(.*u'([^']*)'\)")


class MosquittoNotFound(RuntimeError):
    pass


def find_mosquitto(tool: str = "mosquitto") -> str:
    """The path of a Mosquitto binary (it lives in /usr/sbin on Debian)."""
    path = shutil.which(tool) or shutil.which(tool, path="/usr/sbin:/usr/local/sbin")
    if path is None:
        raise MosquittoNotFound(f"{tool} not found on PATH or in /usr/sbin; {APT_HINT}")
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class MosquittoBroker:
    """A Mosquitto process with its own config; a context manager.

    `endpoint(role)` gives the address and the credentials of `controller`, `mower` or
    `observer` (passwords are random per broker).
    """

    def __init__(self, port: int | None = None, max_packet_bytes: int = MAX_PACKET_BYTES,
                 debug_log: bool = True) -> None:  # fmt: skip
        self.binary = find_mosquitto()
        self.passwd_tool = find_mosquitto("mosquitto_passwd")
        self.host = "127.0.0.1"
        self.port = port or free_port()
        self.max_packet_bytes = max_packet_bytes
        self.debug_log = debug_log
        self.passwords = {role: secrets.token_hex(12) for role in ROLES}
        self._tmp = tempfile.TemporaryDirectory(prefix="mowerlib-mosquitto-")
        self.dir = Path(self._tmp.name)
        self.log_path = self.dir / "mosquitto.log"
        self.process: subprocess.Popen | None = None
        self._write_config()

    # ------------------------------------------------------------------ config
    def _write_config(self) -> None:
        passwd = self.dir / "passwd"
        for i, (user, password) in enumerate(self.passwords.items()):
            create = ["-c"] if i == 0 else []
            run = subprocess.run([self.passwd_tool, *create, "-b", str(passwd), user, password],
                                 capture_output=True, text=True)  # fmt: skip
            if run.returncode != 0:
                raise RuntimeError(f"mosquitto_passwd failed: {run.stderr.strip()}")
        passwd.chmod(0o600)
        acl = self.dir / "acl"
        acl.write_text(ACL)
        acl.chmod(0o600)
        lines = [
            f"listener {self.port} {self.host}",
            "allow_anonymous false",
            f"password_file {passwd}",
            f"acl_file {acl}",
            f"max_packet_size {self.max_packet_bytes}",
            "persistence false",
            # Nagle + delayed ACKs hold back a small message for up to 40 ms when another is
            # unacknowledged: off, as a control link wants
            "set_tcp_nodelay true",
            "log_dest stderr",
            "log_timestamp true",
            "connection_messages true",
            # as root, mosquitto would switch to the 'mosquitto' user, who cannot read our files
            f"user {getpass.getuser()}",
        ]
        lines += ["log_type all"] if self.debug_log else ["log_type error", "log_type warning",
                                                           "log_type notice",
                                                           "log_type information"]  # fmt: skip
        self.config_path = self.dir / "mosquitto.conf"
        self.config_path.write_text("\n".join(lines) + "\n")

    def endpoint(self, role: str) -> MqttEndpoint:
        if role not in self.passwords:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        return MqttEndpoint(self.host, self.port, role, self.passwords[role])

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    # ------------------------------------------------------------------ process
    def start(self, timeout_s: float = 5.0) -> MosquittoBroker:
        if self.running:
            return self
        log = open(self.log_path, "ab")  # appended across restarts
        try:
            self.process = subprocess.Popen([self.binary, "-c", str(self.config_path)],
                                            stdout=log, stderr=log)  # fmt: skip
        finally:
            log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(
                    f"mosquitto exited with code {self.process.returncode}; its log:\n"
                    f"{self.log_text()[-2000:]}"
                )
            try:
                with socket.create_connection((self.host, self.port), timeout=0.2):
                    return self
            except OSError:
                time.sleep(0.01)
        self.stop()
        raise TimeoutError(f"mosquitto did not open port {self.port} within {timeout_s} s")

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stop(self, timeout_s: float = 5.0) -> None:
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.process = None

    def restart(self) -> None:
        self.stop()
        self.start()

    def close(self) -> None:
        self.stop()
        self._tmp.cleanup()

    def __enter__(self) -> MosquittoBroker:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ log
    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def denied_publishes(self) -> list[tuple[str, str, str]]:
        """(user, client id, topic) of every publish the ACL refused (needs `debug_log`)."""
        text = self.log_text()
        users = dict(_CONNECTED_RE.findall(text))  # client id → user name
        return [(users.get(cid, "?"), cid, topic) for cid, topic in _DENIED_RE.findall(text)]

    def denied_counts(self) -> Counter:
        """Refusals by kind: `acl_denied` (a publish the ACL refused), `not_authorised`
        (a connection with wrong or missing credentials)."""
        text = self.log_text()
        return Counter(acl_denied=len(_DENIED_RE.findall(text)),
                       not_authorised=len(_NOT_AUTH_RE.findall(text)))  # fmt: skip
