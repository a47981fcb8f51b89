"""The wire format under the MQTT messages: strict JSON, bounded numbers, named rejections.

`decode_object` takes a payload to a JSON object of this schema version or raises
`Rejected`; the field checkers (`_number`, `_integer`, `_ident`, ...) check one field each;
`encode` writes a message dataclass back. The messages themselves are in
`mowerlib.mqtt.schema`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable
from typing import Any

# the docking behaviour's states and result codes: defined once in core, carried by schema.py
from mowerlib.core.docking import DOCK_ERROR_CODES, DOCK_STATES  # noqa: F401

SCHEMA_VERSION = 2  # 2: sessions announced in the controller's status, estop/release topic
MAX_PAYLOAD_BYTES = 1024  # a command is ~150 bytes, a sim reset ~450; the broker allows more
MAX_SEQ = 2**53  # JSON numbers stay exact below this in every language
MAX_SEQ_STEP = 1000  # 200 s of lost commands at 5 Hz; a larger jump is refused
MAX_INT_DIGITS = 19  # every integer field fits in 64 bits; a longer literal is refused
MAX_WALL_TIME_S = 1e10  # a time stamp (s since the epoch) in [0, this]: up to the year 2286
MAX_DURATION_S = 86400.0  # an elapsed time in [0, this]: a docking takes minutes, not days
MAX_RETRIES = 1000  # a docking's retries in [0, this]
_ID_RE = re.compile(r"[A-Za-z0-9_-]{1,32}")  # no MQTT wildcards, no '/'; always fullmatch
_CLIENT_RE = re.compile(r"[A-Za-z0-9_-]{1,64}")  # client ids are user names: role-<mower id>

# What a virtual mower's sim reset may ask of its reality model: the levels a sweep would
# try, well short of nonsense (a gain error of 1e6 is not a mower)
REALITY_WIRE_LIMITS = {
    "latency_steps": 25, "gain_error": 0.5, "velocity_noise": 1.0, "heading_rate_noise": 1.0,
    "deadband_m_s": 0.5, "camera_lateral_error_m": 0.5, "camera_yaw_error_deg": 30.0,
    "image_noise_sigma": 100.0, "reading_noise_px": 100.0, "drop_probability": 1.0,
    "placement_m": 0.5, "placement_deg": 45.0,  # the node is sent the placed pose itself
}  # fmt: skip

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
    "number_too_long": "an integer literal longer than any field allows",
    "retained": "a retained message on a topic where only live messages count",
    "replayed": "sequence number not above the last accepted in this session",
    "seq_jump": "sequence number too far above the last accepted",
    "retired_session": "a session that was replaced or went offline",
    "unknown_session": "a session its controller has not announced",
    "stale": "sent longer ago than the maximum age",
    "from_future": "sent later than now (clocks disagree)",
    "estop_latched": "the emergency stop is latched",
    "drive_error": "the motor driver raised while taking the command",
    "internal_error": "the handler raised (a bug): the mower stopped",
    "empty_payload": "an empty payload (a retained message cleared) where a message is due",
    "request_replayed": "a dock request id already taken (a replay, byte for byte or "
                        "re-stamped)",
    "queue_full": "the dock request queue was full: refused with a `busy` result",
}
"""Rejection reason → what it means. Every rejection carries one of these."""


def check_mower_id(mower_id: str) -> str:
    if not isinstance(mower_id, str) or not _ID_RE.fullmatch(mower_id):
        raise ValueError(
            f"mower id must be 1–32 letters, digits, '_' or '-' (no '/', '+', '#'), got "
            f"{mower_id!r}"
        )
    return mower_id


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


def _bounded(lo: float, hi: float) -> Callable[[str, Any], float]:
    """A number in [lo, hi] (a negative elapsed time or a time stamp before 1970 is refused)."""

    def check(name: str, value: Any) -> float:
        value = _number(name, value)
        if not lo <= value <= hi:
            raise Rejected("bad_value", f"{name} must be in [{lo:g}, {hi:g}], got {value!r}")
        return value

    return check


_stamp = _bounded(0.0, MAX_WALL_TIME_S)  # a sent_at
_duration = _bounded(0.0, MAX_DURATION_S)  # an elapsed_s


def _text(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise Rejected("bad_type", f"{name} must be a string, got {type(value).__name__}")
    return value


def _ident(name: str, value: Any) -> str:
    value = _text(name, value)
    if not _ID_RE.fullmatch(value):
        raise Rejected("bad_value", f"{name} must be 1–32 of [A-Za-z0-9_-], got {value[:40]!r}")
    return value


def _client(name: str, value: Any) -> str:
    value = _text(name, value)
    if not _CLIENT_RE.fullmatch(value):
        raise Rejected("bad_value", f"{name} must be 1–64 of [A-Za-z0-9_-], got {value[:70]!r}")
    return value


def _ident_or_empty(name: str, value: Any) -> str:
    return "" if value == "" else _ident(name, value)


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


def _reality(name: str, value: Any):
    """A `RealityConfig` within `REALITY_WIRE_LIMITS` (imported here: only a virtual mower,
    which has the simulator, receives one)."""
    from mowerlib.reality import RealityConfig

    if not isinstance(value, dict):
        raise Rejected("bad_type", f"{name} must be an object of RealityConfig fields")
    _exact_fields(value, REALITY_WIRE_LIMITS, name)
    fields = {}
    for key, item in value.items():
        top = REALITY_WIRE_LIMITS[key]
        if key == "latency_steps":
            fields[key] = _integer(f"{name}.{key}", item, 0, top)
            continue
        fields[key] = _number(f"{name}.{key}", item)
        if not 0 <= fields[key] <= top:
            raise Rejected("bad_value", f"{name}.{key} must be in [0, {top}], got {item!r}")
    try:
        return RealityConfig(**fields)
    except ValueError as exc:
        raise Rejected("bad_value", f"{name}: {exc}") from None


def _plain_object_or_none(name: str, value: Any, depth: int = 0) -> dict | None:
    """None, or an object of at most 64 fields whose values are numbers, flags, short text,
    lists of numbers or (one level down) such objects: a world's configuration (a sim reset's
    `world`; the node builds and checks the dataclasses it names)."""
    if value is None and depth == 0:
        return None
    if not isinstance(value, dict) or len(value) > 64:
        raise Rejected("bad_type", f"{name} must be an object of at most 64 fields")
    out: dict[str, Any] = {}
    for key, item in value.items():
        field = f"{name}.{_text(f'{name} key', key)}"
        if isinstance(item, dict) and depth == 0:
            out[key] = _plain_object_or_none(field, item, 1)
        elif isinstance(item, list):
            if len(item) > 16:
                raise Rejected("bad_value", f"{field} must list at most 16 numbers")
            out[key] = [_number(f"{field}[{i}]", v) for i, v in enumerate(item)]
        elif isinstance(item, bool) or isinstance(item, str):
            out[key] = _flag(field, item) if isinstance(item, bool) else _text(field, item)
        else:
            out[key] = _number(field, item)
    return out


def _numbers_or_none(name: str, value: Any) -> tuple[float, ...] | None:
    """None, or a list of at most 64 finite numbers (a MuJoCo body's generalized positions)."""
    if value is None:
        return None
    if not isinstance(value, list) or len(value) > 64:
        raise Rejected("bad_type", f"{name} must be a list of at most 64 numbers, or null")
    return tuple(_number(f"{name}[{i}]", v) for i, v in enumerate(value))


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


def _short_int(literal: str) -> int:
    digits = len(literal.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise Rejected("number_too_long", f"an integer literal of {digits} digits; fields take "
                                          f"at most {MAX_INT_DIGITS}")  # fmt: skip
    return int(literal)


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
        obj = json.loads(text, parse_constant=_no_constants, parse_int=_short_int,
                         object_pairs_hook=_no_duplicates)  # fmt: skip
    except json.JSONDecodeError as exc:
        raise Rejected("malformed_json", str(exc)) from None
    except RecursionError:
        raise Rejected("malformed_json", "nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # Rejected is a ValueError: let it through
        if isinstance(exc, Rejected):
            raise
        raise Rejected("malformed_json", str(exc)[:200]) from None
    if not isinstance(obj, dict):
        raise Rejected("not_object", f"a JSON {type(obj).__name__}, not an object")
    version = obj.get("schema")
    if type(version) is not int or version != SCHEMA_VERSION:
        raise Rejected("bad_schema_version", f"schema {version!r}, this is {SCHEMA_VERSION}")
    return obj


def encode(message: Any) -> bytes:
    """A message dataclass → compact JSON bytes (`repr` floats: exact round trip)."""
    data = {"schema": SCHEMA_VERSION}
    for f in dataclasses.fields(message):
        value = getattr(message, f.name)
        if dataclasses.is_dataclass(value):  # a sim reset's RealityConfig
            value = dataclasses.asdict(value)
        elif isinstance(value, tuple):
            value = list(value)
        data[f.name] = value
    return json.dumps(data, separators=(",", ":"), allow_nan=False).encode()


def _parse(cls, checks: dict[str, Callable], payload, max_bytes: int, what: str,
           optional: tuple[str, ...] = ()):  # fmt: skip
    """A message of `cls`: exactly `checks`' fields, each checked; those in `optional` may
    be left out (null)."""
    obj = decode_object(payload, max_bytes)
    for name in optional:
        obj.setdefault(name, None)
    _exact_fields(obj, {"schema", *checks}, what)
    return cls(**{name: check(name, obj[name]) for name, check in checks.items()})
