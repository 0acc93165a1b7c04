"""Liveliness: the daemon holds tokens while it runs; clients watch them come and go.

A token disappears when its session closes or its process dies (the router notices the
dropped transport), so a watcher sees a daemon that was killed, not only one that quit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import zenoh

from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh._typed import undeclare


class Presence:
    """The daemon's tokens: `forceplan/<cell>/daemon` and one `.../<arm>/alive` per arm."""

    def __init__(self, session: zenoh.Session, cell: str, arms: Sequence[str]) -> None:
        names = [keys.daemon_token(cell), *(keys.arm_token(cell, arm) for arm in arms)]
        self.keys = tuple(names)
        self._tokens = [session.liveliness().declare_token(key) for key in names]

    def close(self) -> None:
        for token in self._tokens:
            undeclare(token)
        self._tokens.clear()


# (key, alive) on a zenoh thread: hand it on with loop.call_soon_threadsafe, do not block.
PresenceCallback = Callable[[str, bool], None]


def watch_presence(
    session: zenoh.Session, key_expr: str, on_change: PresenceCallback
) -> zenoh.Subscriber[None]:
    """Subscribe to tokens under `key_expr`, present ones included (history)."""

    def _on_sample(sample: zenoh.Sample) -> None:
        on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    return session.liveliness().declare_subscriber(key_expr, _on_sample, history=True)
