"""The state stream: a pre-declared publisher, msgpack, and a decimation counter.

`publish` is called once per control step (up to 250 Hz) on the daemon's loop thread; it
sends every `decimation`-th snapshot. Each sent message carries `seq` (consecutive over sent
messages, so a receiver counts losses as gaps) and `cycle` (the publish-call counter).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import zenoh

from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh._typed import undeclare
from forceplan.adapters.zenoh.schemas import STATE_VERSION, encode_state


class StatePublisher:
    """One arm's state stream. Use as a context manager or call `close()` (idempotent)."""

    def __init__(self, session: zenoh.Session, cell: str, arm: str, *, decimation: int = 1) -> None:
        if decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {decimation}")
        self.key = keys.state_key(cell, arm)
        self.decimation = decimation
        self.cycles = 0
        self.sent = 0
        self.errors = 0
        self._header: dict[str, Any] = {"v": STATE_VERSION, "cell": cell, "arm": arm}
        # Reliable + DROP: a slow subscriber never blocks the control loop.
        self._publisher: zenoh.Publisher | None = session.declare_publisher(
            self.key,
            encoding=zenoh.Encoding("application/msgpack"),
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE,
        )

    def publish(self, snapshot: Mapping[str, Any]) -> bool:
        """Count one control step; send it if it falls on the decimation. True if sent."""
        return self.publish_lazy(lambda: snapshot)

    def publish_lazy(self, make: Callable[[], Mapping[str, Any]]) -> bool:
        """As `publish`, building the snapshot only for steps that are sent."""
        self.cycles += 1
        if (self.cycles - 1) % self.decimation or self._publisher is None:
            return False
        try:
            snapshot = make()
        except Exception:  # a snapshot that cannot be built is counted, never raised
            self.errors += 1
            return False
        message = {**snapshot, **self._header, "seq": self.sent, "cycle": self.cycles - 1}
        try:
            self._publisher.put(encode_state(message))
        except (zenoh.ZError, TypeError, ValueError):
            # A value msgpack cannot carry, or a closed session: counted, never raised.
            self.errors += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        if self._publisher is not None:
            undeclare(self._publisher)
            self._publisher = None

    def __enter__(self) -> StatePublisher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
