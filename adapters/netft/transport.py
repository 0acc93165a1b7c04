"""Thin asyncio UDP client around :class:`~forceplan.adapters.netft.session.NetFtSession`.

All protocol logic is in the session; this module only moves datagrams, stamps them with
``loop.time()`` and keeps one timer (``loop.call_at``) that resends the start request after a
silence. The socket is connected to the box, so the kernel drops datagrams from anyone else.

Example::

    async with await NetFtSource.open("192.168.1.1", config=SessionConfig()) as ft:
        await ft.wait_sample(timeout=1.0)
        s = ft.sample(loop.time())   # WrenchSample | None; s.wrench (6,), s.age_s, s.problem
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any, Self

from forceplan.adapters.aio import AsyncClosing
from forceplan.adapters.netft.codec import RDT_PORT
from forceplan.adapters.netft.session import NetFtSession, SessionConfig, WrenchSample

__all__ = ["NetFtSource"]

logger = logging.getLogger("forceplan.netft")


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: NetFtSource) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self._owner._datagram(data)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the box is not there yet: not fatal, keep asking.
        self._owner.socket_errors += 1
        logger.debug("netft: socket error: %r", exc)


class NetFtSource(AsyncClosing):
    """One Net F/T box: streams from it while open, and stops it on :meth:`close`."""

    def __init__(self, session: NetFtSession) -> None:
        self._loop = asyncio.get_running_loop()
        self.session = session
        self._transport: asyncio.DatagramTransport | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._arrived = asyncio.Event()
        self._closed = False
        self.socket_errors = 0

    @classmethod
    async def open(
        cls,
        host: str,
        port: int = RDT_PORT,
        *,
        config: SessionConfig | None = None,
        local_addr: tuple[str, int] | None = None,
    ) -> Self:
        """Connect a UDP socket to the box and send the start request.

        Raises:
            OSError: the socket cannot be opened.
        """
        src = cls(NetFtSession(config))
        src._transport, _ = await src._loop.create_datagram_endpoint(
            lambda: _Protocol(src), remote_addr=(host, port), local_addr=local_addr
        )
        src._send(src.session.start(src._loop.time()))
        src._arm()
        return src

    @property
    def local_address(self) -> tuple[Any, ...]:
        if self._transport is None:
            raise RuntimeError("NetFtSource not open")
        addr: tuple[Any, ...] = self._transport.get_extra_info("sockname")
        return addr

    @property
    def drops(self) -> dict[str, int]:
        return dict(self.session.drops)

    @property
    def stats(self) -> dict[str, int]:
        return dict(self.session.stats)

    def sample(
        self, now: float | None = None, ref_time: float | None = None
    ) -> WrenchSample | None:
        """Newest sample and the mean since the previous call (see ``NetFtSession.take``);
        ``now`` defaults to ``loop.time()``, the clock the datagrams are stamped with."""
        self._arrived.clear()
        return self.session.take(self._loop.time() if now is None else now, ref_time)

    async def wait_sample(self, timeout: float) -> bool:
        """Wait until a record arrives (at once if one came since the last :meth:`sample`);
        False after ``timeout`` s."""
        if self._arrived.is_set():
            return True
        try:
            async with asyncio.timeout(timeout):
                await self._arrived.wait()
        except TimeoutError:
            return False
        return True

    def bias(self) -> None:
        """Ask the box to tare itself (its software bias, command 0x0042)."""
        self._send(self.session.bias_request())

    def _datagram(self, data: bytes) -> None:
        if self.session.receive_datagram(data, self._loop.time()):
            self._arrived.set()

    def _send(self, data: bytes) -> None:
        if self._transport is not None and not self._transport.is_closing():
            self._transport.sendto(data)

    def _arm(self) -> None:
        when = self.session.get_timer()
        if when is not None and not self._closed:
            self._timer = self._loop.call_at(when, self._on_timer)

    def _on_timer(self) -> None:
        self._timer = None
        request = self.session.poll(self._loop.time())
        if request is not None:
            self._send(request)
        self._arm()  # records that came meanwhile moved the deadline: re-arm there

    def close(self) -> None:
        """Send the stop request and close the socket; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._send(self.session.stop())
        if self._transport is not None:
            self._transport.close()
