"""Remote clients of a forceplan daemon over zenoh: commands and the state stream.

These run in a client process (CLI, dashboard, bench), not in the daemon: zenoh callbacks
only update a lock-protected latest-value slot and counters; the caller reads them.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import zenoh

from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh._typed import undeclare
from forceplan.adapters.zenoh.liveliness import watch_presence
from forceplan.adapters.zenoh.schemas import decode_reply, decode_state, encode_request


class ControlClient:
    """Send commands to one cell's daemon. Never raises for a refused or unanswered command:
    the reply map says `ok: false` with an `error` (and `code`)."""

    def __init__(self, session: zenoh.Session, cell: str) -> None:
        self._session = session
        self.cell = cell

    def call(
        self, name: str, fields: dict[str, Any] | None = None, *, timeout: float = 2.0
    ) -> dict[str, Any]:
        key = keys.command_key(self.cell, name)
        replies = self._session.get(key, payload=encode_request(fields), timeout=timeout)
        for reply in replies:
            sample = reply.ok
            if sample is not None:
                return decode_reply(sample.payload.to_bytes())
            error = reply.err
            if error is not None:
                return decode_reply(error.payload.to_bytes())
        return {
            "ok": False,
            "code": "no_reply",
            "error": f"no reply on {key} within {timeout:g} s "
            "(daemon not running, or these credentials may not command)",
        }

    def status(self, *, timeout: float = 2.0) -> dict[str, Any]:
        return self.call("status", timeout=timeout)

    def set_force(self, newtons: float, *, timeout: float = 2.0) -> dict[str, Any]:
        return self.call("set_force", {"newtons": newtons}, timeout=timeout)

    def load_task(self, toml_text: str, *, timeout: float = 2.0) -> dict[str, Any]:
        return self.call("load_task", {"toml": toml_text}, timeout=timeout)


@dataclass
class StreamStats:
    """What a watcher has seen of one arm's stream. `missing` counts `seq` gaps."""

    received: int = 0
    missing: int = 0
    out_of_order: int = 0
    bad: int = 0
    first_seq: int | None = None
    last_seq: int | None = None
    latest: dict[str, Any] = field(default_factory=dict)

    def add(self, message: dict[str, Any]) -> None:
        seq = message.get("seq")
        if not isinstance(seq, int):
            self.bad += 1
            return
        self.received += 1
        self.latest = message
        if self.last_seq is None:
            self.first_seq = seq
        elif seq > self.last_seq + 1:
            self.missing += seq - self.last_seq - 1
        elif seq <= self.last_seq:
            self.out_of_order += 1
            return
        self.last_seq = seq

    def summary(self) -> dict[str, Any]:
        span = (
            0
            if self.first_seq is None or self.last_seq is None
            else (self.last_seq - self.first_seq + 1)
        )
        return {
            "received": self.received,
            "missing": self.missing,
            "out_of_order": self.out_of_order,
            "bad": self.bad,
            "first_seq": self.first_seq,
            "last_seq": self.last_seq,
            "ratio": self.received / span if span else None,
        }


class StateWatcher:
    """Subscribes to a cell's state streams and the daemon's liveliness (context manager)."""

    def __init__(self, session: zenoh.Session, cell: str, arm: str | None = None) -> None:
        self._lock = threading.Lock()
        self._streams: dict[str, StreamStats] = {}
        self._changes: list[tuple[str, dict[str, Any]]] = []
        self.presence: dict[str, bool] = {}
        self.presence_events: list[tuple[str, bool]] = []
        key = keys.state_key(cell, arm) if arm else keys.all_states(cell)
        self._subscriber = session.declare_subscriber(key, self._on_state)
        self._liveliness = watch_presence(session, keys.cell_space(cell), self._on_presence)
        self.daemon_key = keys.daemon_token(cell)

    def _on_state(self, sample: zenoh.Sample) -> None:  # zenoh thread
        message = decode_state(sample.payload.to_bytes())
        arm = str(sample.key_expr).split("/")[2]
        with self._lock:
            stats = self._streams.setdefault(arm, StreamStats())
            if message is None:
                stats.bad += 1
                return
            before = stats.latest.get("state")
            stats.add(message)
            if message.get("state") != before and stats.latest is message:
                self._changes.append((arm, message))

    def _on_presence(self, key: str, alive: bool) -> None:  # zenoh thread
        with self._lock:
            self.presence[key] = alive
            self.presence_events.append((key, alive))

    def daemon_alive(self) -> bool:
        with self._lock:
            return self.presence.get(self.daemon_key, False)

    def take_changes(self) -> list[tuple[str, dict[str, Any]]]:
        """(arm, message) for each state change (and each arm's first message) since the
        last call, in arrival order."""
        with self._lock:
            changes, self._changes = self._changes, []
        return changes

    def snapshot(self) -> dict[str, StreamStats]:
        """A copy of the per-arm stats (latest message included)."""
        with self._lock:
            return {
                arm: StreamStats(**{**vars(stats), "latest": dict(stats.latest)})
                for arm, stats in self._streams.items()
            }

    def close(self) -> None:
        undeclare(self._subscriber)
        undeclare(self._liveliness)

    def __enter__(self) -> StateWatcher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
