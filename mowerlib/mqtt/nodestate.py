"""What a mower node must not forget across a crash: the e-stop latch and every controller
session it has seen.

One small JSON file, written atomically (a temporary file in the same folder, fsync, rename,
fsync of the folder), so after a kill -9 or a power cut it holds either the old state or
the new one, never a torn mix. A file that exists but cannot be read or understood comes
back latched: when in doubt, stop.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from mowerlib.mqtt.schema import Rejected, Topics, parse_estop

log = logging.getLogger(__name__)

__all__ = ["PersistedState", "NodeStateFile", "EstopLatch", "default_state_file"]

FORMAT = 1


@dataclass(frozen=True)
class PersistedState:
    estop: bool = False
    estop_reason: str = ""  # why it latched ("stop", or the rejection reason)
    sessions: tuple[str, ...] = field(default_factory=tuple)  # every session seen
    note: str = ""  # set on load when the file could not be used (then estop is True)


def default_state_file(mower_id: str) -> Path:
    """`$XDG_STATE_HOME/mowerlib/<id>.json` (`~/.local/state/...` when unset)."""
    base = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(base) / "mowerlib" / f"{mower_id}.json"


class NodeStateFile:
    """Load and save a `PersistedState` at `path`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def load(self) -> PersistedState:
        """The saved state; a missing file is a first start (not latched); an unreadable
        or malformed one is latched, with the reason in `note`."""
        if not self.path.exists():
            return PersistedState()
        try:
            data = json.loads(self.path.read_text())
            if not isinstance(data, dict) or data.get("format") != FORMAT:
                found = data.get("format") if isinstance(data, dict) else data
                raise ValueError(f"format {found!r}, expected {FORMAT}")
            estop, reason, sessions = data["estop"], data["estop_reason"], data["sessions"]
            if not (isinstance(estop, bool) and isinstance(reason, str)
                    and isinstance(sessions, list)
                    and all(isinstance(s, str) for s in sessions)):  # fmt: skip
                raise ValueError("fields of the wrong type")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            return PersistedState(True, "state_unreadable", (),
                                  f"{self.path}: {exc}; latched until released")  # fmt: skip
        return PersistedState(estop, reason, tuple(sessions))

    def save(self, state: PersistedState) -> None:
        """Atomically replace the file (raises OSError when the disk refuses)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = {"format": FORMAT, "estop": state.estop, "estop_reason": state.estop_reason,
                "sessions": list(state.sessions)}  # fmt: skip
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp",
                                   dir=self.path.parent)  # fmt: skip
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(data, f, separators=(",", ":"))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)  # keep the folder clean whatever happened
            raise
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


class EstopLatch:
    """The e-stop rule and its memory.

    `judge` says what a message on `estop` or `estop/release` asks for: `"stop"` or
    `"release"`, or raises `Rejected` — which the node treats as a stop too. Only a valid,
    live, fresh `release` on the release topic releases. `latch` saves before it returns;
    `release` saves first and takes effect only when the save worked (a release the disk
    refused leaves the mower latched, which is what a restart would find).
    """

    def __init__(self, topics: Topics, store: NodeStateFile | None, sessions,
                 saved: PersistedState, max_bytes: int) -> None:  # fmt: skip
        self.topics = topics
        self.store = store
        self.sessions = sessions  # a SessionTable: saved beside the latch
        self.latched = saved.estop
        self.reason = saved.estop_reason
        self.max_bytes = max_bytes

    def judge(self, payload: bytes, topic: str, retained: bool, check_age) -> str:
        if retained:
            raise Rejected("retained", "a retained estop message is not a live one")
        msg = parse_estop(payload, self.max_bytes)
        if topic == self.topics.estop_release:
            if msg.action != "release":
                raise Rejected("bad_value", f"only 'release' goes on {topic}, got {msg.action!r}")
            check_age(msg.sent_at)
            return "release"
        if msg.action != "stop":
            raise Rejected("bad_value", f"a release goes on {self.topics.estop_release} (the "
                                        "operator's right), not here")  # fmt: skip
        return "stop"

    def latch(self, why: str) -> None:
        self.latched, self.reason = True, why
        self.save_quietly()

    def release(self) -> bool:
        """True when it was latched and is released now."""
        if not self.latched:
            return False
        try:
            self._save(latched=False)
        except OSError:
            log.exception("could not save the release; the estop stays latched")
            return False
        self.latched, self.reason = False, ""
        return True

    def save_quietly(self) -> None:
        """Save the latch and the sessions; a disk error is logged (the mower is stopped
        already when it matters)."""
        try:
            self._save(self.latched)
        except OSError:
            log.exception("could not save the node state to %s", self.store.path)

    def _save(self, latched: bool) -> None:
        if self.store is not None:
            self.store.save(PersistedState(latched, self.reason if latched else "",
                                           tuple(self.sessions.snapshot())))  # fmt: skip
