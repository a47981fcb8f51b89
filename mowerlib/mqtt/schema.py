"""The MQTT messages between the controller and the mower: topics, versioned JSON, validation.

Topics, for a mower called `<id>`:

| topic | who writes | payload |
|---|---|---|
| `mower/<id>/cmd` | controller | `Command`: velocity at 5 Hz, QoS 0 |
| `mower/<id>/state` | mower | `State`: per simulation step (lockstep) or at 5 Hz (realtime) |
| `mower/<id>/status/controller` | controller | `Status`, retained; its Last Will says `offline` |
| `mower/<id>/status/mower` | mower | `Status`, retained; its Last Will says `offline` |
| `mower/<id>/estop` | controller | `Estop`: `stop` latches a stop until a `release` |
| `mower/<id>/sim` | controller | `SimReset` / `SimStop`: virtual mower only, lockstep trials |

Every payload is one UTF-8 JSON object with exactly the fields of its message (no more, no
fewer), a `schema` version first checked, and numbers that are finite (`NaN`, `Infinity` and
overflowing literals such as `1e999` are refused). A message that fails raises `Rejected`
with a short `reason` from `REASONS` (what the mower counts) and a `detail` for the log.

A command is then checked against the session it belongs to (`CommandValidator`): the
sequence number must increase within a session (else `replayed`); a session that was
replaced is not accepted again (`retired_session`); a command older than `max_age_s` is
`stale` and one from more than `future_tolerance_s` ahead is `from_future` — both only
meaningful when the two clocks agree (the same machine, or NTP), so the age check can be
switched off with `max_age_s=None`. A valid command's v and ω are clamped to the configured
`VelocityLimits` (counted as clamped, not rejected): a value in range passes bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mowerlib.reality import RealityConfig

__all__ = [
    "SCHEMA_VERSION",
    "MAX_PAYLOAD_BYTES",
    "REASONS",
    "Topics",
    "Rejected",
    "Command",
    "State",
    "Status",
    "Estop",
    "SimReset",
    "SimStop",
    "VelocityLimits",
    "CommandValidator",
    "AcceptedCommand",
    "parse_command",
    "parse_state",
    "parse_status",
    "parse_estop",
    "parse_sim",
    "encode",
    "check_mower_id",
]

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 1024  # a command is ~150 bytes, a sim reset ~450; the broker allows more
MAX_SEQ = 2**53  # JSON numbers stay exact below this in every language
_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")  # no MQTT wildcards, no '/'

REASONS = {
    "too_large": "payload above the size limit",
    "not_utf8": "payload is not UTF-8 text",
    "malformed_json": "payload is not valid JSON",
    "not_finite": "a NaN or infinite number",
    "duplicate_field": "a field given twice",
    "not_object": "payload is not a JSON object",
    "bad_schema_version": "schema field missing or not this version",
    "unknown_fields": "fields this message does not have",
    "missing_fields": "fields this message needs are absent",
    "bad_type": "a field of the wrong type",
    "bad_value": "a field outside what it can be",
    "replayed": "sequence number not above the last accepted in this session",
    "retired_session": "a session that a newer one replaced",
    "stale": "sent longer ago than the maximum age",
    "from_future": "sent later than now (clocks disagree)",
    "estop_latched": "the emergency stop is latched",
}
"""Rejection reason → what it means. Every rejection carries one of these."""


def check_mower_id(mower_id: str) -> str:
    if not isinstance(mower_id, str) or not _ID_RE.match(mower_id):
        raise ValueError(
            f"mower id must be 1–32 letters, digits, '_' or '-' (no '/', '+', '#'), got "
            f"{mower_id!r}"
        )
    return mower_id


@dataclass(frozen=True)
class Topics:
    """The topics of one mower."""

    mower_id: str

    def __post_init__(self) -> None:
        check_mower_id(self.mower_id)

    @property
    def root(self) -> str:
        return f"mower/{self.mower_id}"

    @property
    def cmd(self) -> str:
        return f"{self.root}/cmd"

    @property
    def state(self) -> str:
        return f"{self.root}/state"

    @property
    def estop(self) -> str:
        return f"{self.root}/estop"

    @property
    def sim(self) -> str:
        return f"{self.root}/sim"

    @property
    def status_controller(self) -> str:
        return f"{self.root}/status/controller"

    @property
    def status_mower(self) -> str:
        return f"{self.root}/status/mower"


class Rejected(ValueError):
    """A message refused; `reason` is a key of `REASONS`, `detail` says what was wrong."""

    def __init__(self, reason: str, detail: str) -> None:
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


# ---------------------------------------------------------------------- field checkers
def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise Rejected("bad_type", f"{name} must be a number, got {type(value).__name__}")
    value = float(value) if isinstance(value, int) else value
    if not math.isfinite(value):
        raise Rejected("not_finite", f"{name} must be finite, got {value!r}")
    return value


def _integer(name: str, value: Any, lo: int = 0, hi: int = MAX_SEQ) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise Rejected("bad_type", f"{name} must be an integer, got {type(value).__name__}")
    if not lo <= value <= hi:
        raise Rejected("bad_value", f"{name} must be in [{lo}, {hi}], got {value}")
    return value


def _text(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise Rejected("bad_type", f"{name} must be a string, got {type(value).__name__}")
    return value


def _ident(name: str, value: Any) -> str:
    value = _text(name, value)
    if not _ID_RE.match(value):
        raise Rejected("bad_value", f"{name} must be 1–32 of [A-Za-z0-9_-], got {value[:40]!r}")
    return value


def _choice(*allowed: str) -> Callable[[str, Any], str]:
    def check(name: str, value: Any) -> str:
        value = _text(name, value)
        if value not in allowed:
            raise Rejected("bad_value", f"{name} must be one of {allowed}, got {value[:40]!r}")
        return value

    return check


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise Rejected("bad_type", f"{name} must be true or false, got {type(value).__name__}")
    return value


def _pose(name: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise Rejected("bad_type", f"{name} must be a list [X m, Y m, θ rad]")
    return tuple(_number(f"{name}[{i}]", p) for i, p in enumerate(value))  # type: ignore[return-value]


def _pose_or_none(name: str, value: Any) -> tuple[float, float, float] | None:
    return None if value is None else _pose(name, value)


def _seed(name: str, value: Any) -> int | list[int]:
    """What `np.random.default_rng` takes: an int ≥ 0 or a list of up to 8 of them."""
    if isinstance(value, list):
        if not 1 <= len(value) <= 8:
            raise Rejected("bad_value", f"{name} as a list must have 1–8 integers")
        return [_integer(f"{name}[{i}]", s, 0, 2**63 - 1) for i, s in enumerate(value)]
    return _integer(name, value, 0, 2**63 - 1)


def _reality(name: str, value: Any) -> RealityConfig:
    if not isinstance(value, dict):
        raise Rejected("bad_type", f"{name} must be an object of RealityConfig fields")
    known = {f.name for f in dataclasses.fields(RealityConfig)}
    _exact_fields(value, known, name)
    fields = {}
    for key, item in value.items():
        fields[key] = (_integer(f"{name}.{key}", item, 0, 1000) if key == "latency_steps"
                       else _number(f"{name}.{key}", item))  # fmt: skip
    try:
        return RealityConfig(**fields)
    except ValueError as exc:
        raise Rejected("bad_value", f"{name}: {exc}") from None


def _counts(name: str, value: Any) -> dict[str, int]:
    if not isinstance(value, dict):
        raise Rejected("bad_type", f"{name} must be an object of counts")
    return {_text(f"{name} key", k): _integer(f"{name}.{k}", v) for k, v in value.items()}


def _exact_fields(obj: dict, fields, what: str) -> None:
    unknown = sorted(set(obj) - set(fields))
    if unknown:
        raise Rejected("unknown_fields", f"{what}: unknown fields {unknown[:5]}")
    missing = sorted(set(fields) - set(obj))
    if missing:
        raise Rejected("missing_fields", f"{what}: missing fields {missing}")


# ---------------------------------------------------------------------- JSON layer
def _no_constants(token: str) -> None:
    raise Rejected("not_finite", f"JSON constant {token} is not a finite number")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise Rejected("duplicate_field", f"field {key!r} given twice")
        out[key] = value
    return out


def decode_object(payload: bytes | str, max_bytes: int = MAX_PAYLOAD_BYTES) -> dict:
    """Size, UTF-8, strict JSON (no NaN/Infinity, no duplicate keys), an object, this schema."""
    raw = payload.encode() if isinstance(payload, str) else bytes(payload)
    if len(raw) > max_bytes:
        raise Rejected("too_large", f"{len(raw)} bytes, the limit is {max_bytes}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise Rejected("not_utf8", str(exc)) from None
    try:
        obj = json.loads(text, parse_constant=_no_constants, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise Rejected("malformed_json", str(exc)) from None
    except RecursionError:
        raise Rejected("malformed_json", "nested too deeply") from None
    if not isinstance(obj, dict):
        raise Rejected("not_object", f"a JSON {type(obj).__name__}, not an object")
    version = obj.get("schema")
    if isinstance(version, bool) or version != SCHEMA_VERSION:
        raise Rejected("bad_schema_version", f"schema {version!r}, this is {SCHEMA_VERSION}")
    return obj


def encode(message: Any) -> bytes:
    """A message dataclass → compact JSON bytes (`repr` floats: exact round trip)."""
    data = {"schema": SCHEMA_VERSION}
    for f in dataclasses.fields(message):
        value = getattr(message, f.name)
        if isinstance(value, RealityConfig):
            value = dataclasses.asdict(value)
        elif isinstance(value, tuple):
            value = list(value)
        data[f.name] = value
    return json.dumps(data, separators=(",", ":"), allow_nan=False).encode()


def _parse(cls, checks: dict[str, Callable], payload, max_bytes: int, what: str):
    obj = decode_object(payload, max_bytes)
    _exact_fields(obj, {"schema", *checks}, what)
    return cls(**{name: check(name, obj[name]) for name, check in checks.items()})


# ---------------------------------------------------------------------- messages
@dataclass(frozen=True)
class Command:
    """A velocity command: v m/s forward, ω rad/s counter-clockwise."""

    session: str  # one controller run; a new run starts a new session
    seq: int  # increases by one per command within the session
    sent_at: float  # the sender's wall clock (s since the epoch) at the tick it belongs to
    v: float
    omega: float


_COMMAND = {"session": _ident, "seq": _integer, "sent_at": _number, "v": _number,
            "omega": _number}  # fmt: skip


def parse_command(payload, max_bytes: int = MAX_PAYLOAD_BYTES) -> Command:
    return _parse(Command, _COMMAND, payload, max_bytes, "command")


@dataclass(frozen=True)
class State:
    """What the mower reports. `pose` is the true pose of the virtual mower (None for a real
    one without localisation); `step` counts simulation steps since the last sim reset."""

    mower: str
    seq: int  # state messages sent by this node run
    sent_at: float
    mode: str  # "lockstep" or "realtime"
    event: str  # "reset", "step", "stop", "tick"
    trial: int  # the last sim reset's trial number, −1 before any
    step: int
    pose: tuple[float, float, float] | None
    v: float  # the command the drive holds now
    omega: float
    stopped: bool
    stop_reason: str  # why it is stopped ("" while driving)
    estop: bool  # the emergency stop is latched
    applied_session: str  # the last applied command's session ("" before any)
    applied_seq: int  # and sequence number (−1 before any)
    applied_sent_at: float  # and its time stamp (0 before any)
    accepted: int
    clamped: int
    rejected: dict[str, int]


_STATE = {
    "mower": _ident, "seq": _integer, "sent_at": _number,
    "mode": _choice("lockstep", "realtime"),
    "event": _choice("reset", "step", "stop", "tick"),
    "trial": lambda n, v: _integer(n, v, -1), "step": _integer, "pose": _pose_or_none,
    "v": _number, "omega": _number, "stopped": _flag, "stop_reason": _text, "estop": _flag,
    "applied_session": _text, "applied_seq": lambda n, v: _integer(n, v, -1),
    "applied_sent_at": _number, "accepted": _integer, "clamped": _integer, "rejected": _counts,
}  # fmt: skip


def parse_state(payload, max_bytes: int = 4 * MAX_PAYLOAD_BYTES) -> State:
    return _parse(State, _STATE, payload, max_bytes, "state")


@dataclass(frozen=True)
class Status:
    """`online` when a client connects; `offline` on a clean exit or as its Last Will."""

    role: str  # "controller" or "mower"
    status: str  # "online" or "offline"
    client: str  # the MQTT client id
    sent_at: float  # for a Last Will: the time the will was registered (at connect)


_STATUS = {"role": _choice("controller", "mower"), "status": _choice("online", "offline"),
           "client": _ident, "sent_at": _number}  # fmt: skip


def parse_status(payload, max_bytes: int = MAX_PAYLOAD_BYTES) -> Status:
    return _parse(Status, _STATUS, payload, max_bytes, "status")


@dataclass(frozen=True)
class Estop:
    """`stop` latches the emergency stop; `release` unlatches it (the mower stays stopped
    until the next valid command)."""

    action: str
    sent_at: float


_ESTOP = {"action": _choice("stop", "release"), "sent_at": _number}


def parse_estop(payload, max_bytes: int = MAX_PAYLOAD_BYTES) -> Estop:
    return _parse(Estop, _ESTOP, payload, max_bytes, "estop")


@dataclass(frozen=True)
class SimReset:
    """Put the virtual mower at `pose` with a fresh `SimulatedMower(pose, reality, dt,
    np.random.default_rng(seed))` — exactly what an in-process trial builds."""

    op: str  # "reset"
    session: str
    trial: int
    sent_at: float
    pose: tuple[float, float, float]  # X m, Y m, θ rad
    seed: int | list[int]
    reality: RealityConfig


@dataclass(frozen=True)
class SimStop:
    """End the trial as `run_closed_loop` does: `SimulatedMower.stop()` (zero, drain)."""

    op: str  # "stop"
    session: str
    trial: int
    sent_at: float


_SIM_COMMON = {"op": _choice("reset", "stop"), "session": _ident, "trial": _integer,
               "sent_at": _number}  # fmt: skip
_SIM_RESET = {**_SIM_COMMON, "pose": _pose, "seed": _seed, "reality": _reality}


def parse_sim(payload, max_bytes: int = MAX_PAYLOAD_BYTES) -> SimReset | SimStop:
    obj = decode_object(payload, max_bytes)
    op = obj.get("op")
    if op == "reset":
        checks, cls = _SIM_RESET, SimReset
    elif op == "stop":
        checks, cls = _SIM_COMMON, SimStop
    else:
        raise Rejected("bad_value", f"sim op must be 'reset' or 'stop', got {op!r}"[:80])
    _exact_fields(obj, {"schema", *checks}, f"sim {op}")
    return cls(**{name: check(name, obj[name]) for name, check in checks.items()})


# ---------------------------------------------------------------------- command checks
@dataclass(frozen=True)
class VelocityLimits:
    """The mower's velocity envelope; commands outside are clamped to it."""

    v_min_m_s: float = -0.1  # reversing, slowly
    v_max_m_s: float = 0.3  # above the fastest action (0.2 m/s)
    omega_max_rad_s: float = 1.0  # above the sharpest action (0.6 rad/s)

    def __post_init__(self) -> None:
        if not self.v_min_m_s <= 0 <= self.v_max_m_s or self.omega_max_rad_s < 0:
            raise ValueError(
                f"limits must contain zero: v in [{self.v_min_m_s}, {self.v_max_m_s}], "
                f"|ω| ≤ {self.omega_max_rad_s}"
            )

    def clamp(self, v: float, omega: float) -> tuple[float, float, bool]:
        cv = min(max(v, self.v_min_m_s), self.v_max_m_s)
        cw = min(max(omega, -self.omega_max_rad_s), self.omega_max_rad_s)
        return cv, cw, (cv != v or cw != omega)


@dataclass(frozen=True)
class AcceptedCommand:
    command: Command
    v: float  # after clamping
    omega: float
    clamped: bool
    age_s: float  # receive time − sent_at


class CommandValidator:
    """Parses commands and tracks sessions: one of `Rejected` or an `AcceptedCommand`.

    Not thread-safe on its own: the mower node calls it under its lock.
    """

    RETIRED_KEEP = 16

    def __init__(
        self,
        limits: VelocityLimits | None = None,
        max_age_s: float | None = 0.25,
        future_tolerance_s: float = 0.05,
        max_bytes: int = MAX_PAYLOAD_BYTES,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.limits = limits or VelocityLimits()
        self.max_age_s = max_age_s
        self.future_tolerance_s = future_tolerance_s
        self.max_bytes = max_bytes
        self.clock = clock
        self.session = ""
        self.last_seq = -1
        self.retired: list[str] = []

    def check_age(self, sent_at: float, now: float | None = None) -> float:
        now = self.clock() if now is None else now
        age = now - sent_at
        if self.max_age_s is not None:
            if age > self.max_age_s:
                raise Rejected("stale", f"sent {age:.3f} s ago, the limit is {self.max_age_s} s")
            if age < -self.future_tolerance_s:
                raise Rejected("from_future", f"sent {-age:.3f} s in the future")
        return age

    def validate(self, payload, now: float | None = None) -> AcceptedCommand:
        cmd = parse_command(payload, self.max_bytes)
        if cmd.session in self.retired:
            raise Rejected("retired_session", f"session {cmd.session} was replaced")
        if cmd.session == self.session and cmd.seq <= self.last_seq:
            raise Rejected("replayed", f"seq {cmd.seq} ≤ last accepted {self.last_seq}")
        age = self.check_age(cmd.sent_at, now)
        if cmd.session != self.session:  # a new controller run takes over
            if self.session:
                self.retired = [*self.retired, self.session][-self.RETIRED_KEEP :]
            self.session = cmd.session
        self.last_seq = cmd.seq
        v, omega, clamped = self.limits.clamp(cmd.v, cmd.omega)
        return AcceptedCommand(cmd, v, omega, clamped, age)
