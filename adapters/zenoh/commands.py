"""Command queryables: `forceplan/<cell>/cmd/*`, msgpack in, msgpack `{ok, ...}` out.

Threading. Queryable callbacks run on zenoh threads, the daemon's API must run on its asyncio
loop. The callback decodes and validates the request (pure, cheap), answers malformed or
unknown requests at once, and hands valid ones to the loop with `loop.call_soon_threadsafe`.
The loop runs the handler and replies (a zenoh call from a non-zenoh thread is fine), then
drops the query, which finalises it. So a zenoh thread never blocks on the loop, and a
command costs no polling latency; at most `max_pending` commands wait for the loop (more
are refused "busy"), and a stalled loop shows as a client-side timeout.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections import Counter
from collections.abc import Callable

import zenoh

from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh._typed import drop, undeclare
from forceplan.adapters.zenoh.schemas import RequestError, decode_request, error_reply

log = logging.getLogger(__name__)

# (command name, validated request) -> reply bytes; runs on the loop, must not raise.
Handler = Callable[[str, object], bytes]
_MSGPACK = zenoh.Encoding("application/msgpack")


class CommandServer:
    """Serves one cell's command key space until `close()` (idempotent)."""

    def __init__(
        self,
        session: zenoh.Session,
        cell: str,
        handler: Handler,
        loop: asyncio.AbstractEventLoop,
        *,
        max_pending: int = 32,
    ) -> None:
        self._handler = handler
        self._loop = loop
        self._max_pending = max_pending
        self._pending = 0
        self._lock = threading.Lock()
        self.rejected: Counter[str] = Counter()
        self.served = 0
        self._queryable: zenoh.Queryable[None] | None = session.declare_queryable(
            keys.command_space(cell), self._on_query, complete=True
        )

    # --- zenoh thread -------------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        try:
            name = keys.command_name(str(query.key_expr)) or ""
            raw = query.payload
            request = decode_request(name, raw.to_bytes() if raw is not None else b"")
        except RequestError as exc:
            self._refuse(query, "invalid", str(exc))
            return
        with self._lock:
            if self._pending >= self._max_pending:
                busy = True
            else:
                busy = False
                self._pending += 1
        if busy:
            self._refuse(query, "busy", "daemon busy: too many commands waiting, retry")
            return
        try:
            self._loop.call_soon_threadsafe(self._serve, query, name, request)
        except RuntimeError:  # loop closed: the daemon is going away
            self._done()
            self._refuse(query, "closed", "daemon is shutting down")

    def _refuse(self, query: zenoh.Query, reason: str, error: str) -> None:
        self.rejected[reason] += 1
        log.info("command refused (%s): %s", reason, error)
        _reply(query, error_reply(error, reason))

    # --- loop thread --------------------------------------------------------------------
    def _serve(self, query: zenoh.Query, name: str, request: object) -> None:
        try:
            payload = self._handler(name, request)
        except Exception as exc:  # the handler must not raise; if it does, say so, stay up
            log.exception("command %s failed", name)
            payload = error_reply(
                f"internal error in {name}: {type(exc).__name__}: {exc}", "internal"
            )
        finally:
            self._done()
        self.served += 1
        _reply(query, payload)

    def _done(self) -> None:
        with self._lock:
            self._pending -= 1

    def close(self) -> None:
        if self._queryable is not None:
            undeclare(self._queryable)
            self._queryable = None


def _reply(query: zenoh.Query, payload: bytes) -> None:
    try:
        try:
            query.reply(query.key_expr, payload, encoding=_MSGPACK)
        except zenoh.ZError:  # a wildcard query key cannot carry a reply sample
            query.reply_err(payload, encoding=_MSGPACK)
    except zenoh.ZError as exc:  # the querier went away: nothing left to tell it
        log.info("could not reply to %s: %s", query.key_expr, exc)
    finally:
        drop(query)
