"""Thin asyncio UDP transports around the sans-I/O EGM sessions.

All protocol logic lives in :mod:`forceplan.adapters.egm.session`; this module only moves
datagrams, stamps them with ``loop.time()``, keeps one ``loop.call_at`` timer for the session's
deadline and keeps the newest value in a latest-value slot (older values are overwritten: that
is the EGM rule, the newest packet wins). Works on the default asyncio loop and on uvloop.

Example (service side)::

    async with await EgmSensorEndpoint.open("0.0.0.0", 6511) as ep:
        while True:
            fb = await ep.next_feedback(timeout=0.1)
            if fb is None:
                ...  # watchdog: no feedback for 100 ms
                continue
            ep.send_command(joints=target)
"""

from __future__ import annotations

import asyncio
import errno
import fcntl
import logging
import os
import socket
import struct
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Generic, Self, TypeVar, Unpack

from forceplan.adapters.aio import AsyncClosing
from forceplan.adapters.clocks import realtime_to_monotonic
from forceplan.adapters.egm.codec import EgmError
from forceplan.adapters.egm.messages import RobotFeedback, SensorCommand
from forceplan.adapters.egm.session import (
    Address,
    CommandReceived,
    Dropped,
    EgmEvent,
    FeedbackReceived,
    RobotSession,
    SensorSession,
    SequenceGap,
    SessionLost,
    SessionStarted,
    Targets,
)

__all__ = ["EgmClosedError", "EgmRobotEndpoint", "EgmSensorEndpoint"]

logger = logging.getLogger("forceplan.egm")

_Session = TypeVar("_Session", SensorSession, RobotSession)

# A burst of robot datagrams (~150 B each at 250 Hz) must not overflow the kernel's queue while
# the loop is busy: ask for 1 MiB (Linux caps it at net.core.rmem_max and reports what it gave).
RECEIVE_BUFFER_BYTES = 1 << 20
EVENT_QUEUE = 256  # session events kept for the owner; older ones are dropped and counted


_SIOCGSTAMPNS = 0x8907  # Linux: the kernel's receive time of the socket's last datagram
_TIMESPEC = struct.Struct("qq")  # struct timespec on 64-bit Linux
_TIMESPEC_BUFFER = bytes(_TIMESPEC.size)


def enable_kernel_stamps(fd: int) -> bool:
    """Have the kernel stamp each datagram `fd` receives (the first SIOCGSTAMPNS does);
    False where the OS has no such call."""
    try:
        fcntl.ioctl(fd, _SIOCGSTAMPNS, _TIMESPEC_BUFFER)
    except OSError as exc:
        return exc.errno == errno.ENOENT  # enabled: no datagram stamped yet
    return True


def kernel_receive_time(fd: int) -> float | None:
    """When the datagram last read from `fd` reached its socket, by the kernel's stamp, on
    the monotonic clock (s); None when there is no stamp. One syscall, about 2 µs."""
    try:
        stamp: bytes = fcntl.ioctl(fd, _SIOCGSTAMPNS, _TIMESPEC_BUFFER)
    except OSError:
        return None
    sec, nsec = _TIMESPEC.unpack(stamp)
    return realtime_to_monotonic(sec, nsec)


def kernel_drops(sock: socket.socket) -> int | None:
    """Datagrams the kernel dropped on `sock` (its receive queue was full), where the OS says:
    the `drops` column of /proc/net/udp{,6} for the socket's inode (Linux). None elsewhere."""
    inode = os.fstat(sock.fileno()).st_ino
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table) as rows:
                for row in rows:
                    fields = row.split()
                    if len(fields) >= 13 and fields[9] == str(inode):
                        return int(fields[12])
        except OSError:
            return None
    return None


_REPORTED_DROPS = frozenset({"foreign_address", "foreign_peer", "implausible"})


def _resolve(waiter: asyncio.Future[None]) -> None:
    if not waiter.done():
        waiter.set_result(None)


class EgmClosedError(EgmError):
    """The endpoint was closed (raised by waits that can no longer complete)."""


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: _Endpoint[Any]) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._owner._datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # e.g. ICMP port unreachable after the peer went away; not fatal for UDP.
        self._owner.socket_errors += 1
        logger.debug("egm: socket error: %r", exc)

    def connection_lost(self, exc: Exception | None) -> None:
        self._owner._lost(exc)


class _Endpoint(AsyncClosing, Generic[_Session]):
    """Shared plumbing: socket, latest-value wakeups, close, async context manager."""

    def __init__(self, session: _Session) -> None:
        self.session: _Session = session
        self._loop = asyncio.get_running_loop()
        self._transport: asyncio.DatagramTransport | None = None
        # Waits on one future each, woken by the datagram callback, with a plain timer:
        # an Event plus asyncio.timeout cost 2.5x as much per robot cycle.
        self._waiters: list[asyncio.Future[None]] = []
        self._closed = False
        self._lost_future: asyncio.Future[None] = self._loop.create_future()
        self._count = 0  # values put in the latest-value slot
        self._returned = 0  # value count at the last next_*() return
        self._superseded = 0
        self.received = 0
        """Datagrams received (valid or not)."""
        self.sent = 0
        """Datagrams sent."""
        self.socket_errors = 0
        """Errors reported by the socket (error_received)."""
        self.receive_buffer = 0
        """The socket's receive buffer, bytes, as the kernel granted it."""
        self._stamp_fd: int | None = None  # the socket, where the kernel stamps datagrams

    async def _bind(self, local_addr: tuple[str, int]) -> None:
        transport, _ = await self._loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=local_addr
        )
        self._transport = transport
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            self.receive_buffer = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
            self._stamp_fd = sock.fileno() if enable_kernel_stamps(sock.fileno()) else None

    @property
    def drops(self) -> dict[str, int]:
        """Dropped datagrams by reason (the session's counter)."""
        return dict(self.session.drops)

    def kernel_drops(self) -> int | None:
        """Datagrams the kernel dropped for this socket (None where the OS does not say)."""
        sock = None if self._transport is None else self._transport.get_extra_info("socket")
        return None if sock is None else kernel_drops(sock)

    @property
    def local_address(self) -> Address:
        """The bound ``(host, port)`` (read the port back after binding port 0)."""
        if self._transport is None:
            raise EgmClosedError("endpoint not open")
        addr: Address = self._transport.get_extra_info("sockname")
        return addr

    @property
    def closed(self) -> bool:
        return self._closed

    def _datagram(self, data: bytes, addr: Address) -> None:
        raise NotImplementedError

    def _publish(self) -> None:
        self._count += 1
        self._wake()

    def _wake(self) -> None:
        for waiter in self._waiters:
            _resolve(waiter)

    @property
    def superseded(self) -> int:
        """Values that a newer one replaced before anybody took them (newest wins)."""
        return self._superseded

    def _take_newer(self) -> bool:
        """Mark the newest value returned, if it is newer than the last one; no wait."""
        if self._count == self._returned:
            return False
        self._superseded += self._count - self._returned - 1
        self._returned = self._count
        return True

    async def _wait_newer(self, timeout: float | None) -> bool:
        """Wait for a value newer than the last one returned; False on timeout."""
        if self._take_newer():  # already here: no timer, no wait
            return True
        if self._closed:
            raise EgmClosedError("endpoint closed")
        waiter: asyncio.Future[None] = self._loop.create_future()
        self._waiters.append(waiter)
        timer = None if timeout is None else self._loop.call_later(timeout, _resolve, waiter)
        try:
            await waiter
        finally:
            if timer is not None:
                timer.cancel()
            self._waiters.remove(waiter)
        # A loop that was stalled (a loaded machine) runs the datagram's callback and the
        # timer in the same pass, and the timer may win: what arrived, arrived.
        if self._take_newer():
            return True
        if self._closed:
            raise EgmClosedError("endpoint closed")
        return False

    def _sendto(self, data: bytes, addr: Address) -> bool:
        if self._closed or self._transport is None:
            return False
        self._transport.sendto(data, addr)
        self.sent += 1
        return True

    def _lost(self, exc: Exception | None) -> None:
        if exc is not None:
            logger.warning("egm: socket lost: %r", exc)
        self._closed = True
        self._wake()
        if not self._lost_future.done():
            self._lost_future.set_result(None)

    def close(self) -> None:
        """Close the socket; idempotent. Pending waits raise :class:`EgmClosedError`."""
        if self._closed:
            return
        self._closed = True
        self._wake()
        if self._transport is not None:
            self._transport.close()
        else:  # pragma: no cover - close before bind finished
            self._lost(None)

    async def wait_closed(self) -> None:
        """Wait until the socket is really closed."""
        await asyncio.shield(self._lost_future)


class EgmSensorEndpoint(_Endpoint[SensorSession]):
    """Service side of one EGM channel: a UDP server fed into a :class:`SensorSession`."""

    def __init__(self, session: SensorSession) -> None:
        super().__init__(session)
        self.latest: FeedbackReceived | None = None
        """Newest accepted feedback event (feedback, robot address, arrival time)."""
        self.latest_arrival_perf: float | None = None
        """`time.perf_counter()` when the newest feedback arrived (the loop's clock may
        have only millisecond resolution, too coarse to time a control step)."""
        self.latest_kernel_arrival: float | None = None
        """When the newest feedback reached the socket, by the kernel's stamp, on the same
        monotonic clock (None where the OS does not stamp): before it, the wire and the
        robot; after it, the loop's own wake-up."""
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at = 0.0  # loop time the pending timer fires at
        self.events: deque[EgmEvent] = deque(maxlen=EVENT_QUEUE)
        """Session events other than feedback (SessionStarted, SessionLost, SequenceGap,
        Dropped for foreign addresses), oldest first, for the owner to drain."""
        self.events_overflowed = 0
        self.on_feedback: Callable[[], None] | None = None
        """Called on the loop's thread right after a datagram brought accepted feedback (its
        events queued first): an owner can answer from there, with no task to wake."""

    @classmethod
    async def open(
        cls, host: str = "0.0.0.0", port: int = 6510, *, session: SensorSession | None = None
    ) -> Self:
        """Bind ``(host, port)`` (port 0: any free port, see :attr:`local_address`).

        Raises:
            OSError: the address cannot be bound.
        """
        ep = cls(session if session is not None else SensorSession())
        await ep._bind((host, port))
        return ep

    @property
    def peer(self) -> Address | None:
        """The robot's address in the current session (commands go there)."""
        return self.session.peer

    @property
    def latest_feedback(self) -> RobotFeedback | None:
        return None if self.latest is None else self.latest.feedback

    def _datagram(self, data: bytes, addr: Address) -> None:
        self.received += 1
        count = self._count
        self._handle(self.session.receive_datagram(data, addr, self._loop.time()))
        self._arm_timer()
        if self._count != count and self.on_feedback is not None:
            self.on_feedback()

    def _handle(self, events: list[EgmEvent]) -> None:
        for ev in events:
            if isinstance(ev, FeedbackReceived):
                self.latest = ev
                self.latest_arrival_perf = time.perf_counter()
                fd = self._stamp_fd
                self.latest_kernel_arrival = None if fd is None else kernel_receive_time(fd)
                self._publish()
            elif isinstance(ev, SessionStarted | SessionLost | SequenceGap | Dropped):
                if isinstance(ev, Dropped) and ev.reason not in _REPORTED_DROPS:
                    continue  # decode errors are counted in drops, not queued one by one
                if len(self.events) == self.events.maxlen:
                    self.events_overflowed += 1
                self.events.append(ev)

    def _arm_timer(self) -> None:
        # Every feedback moves the session's deadline a little later. Re-arming a loop timer
        # per datagram costs more than the rest of the handler: a pending timer that fires
        # early finds nothing due and re-arms at the deadline of that moment, so it is kept
        # unless the deadline moved earlier than it.
        when = self.session.get_timer()
        if when is None or self._closed:
            return  # a pending timer finds nothing to report
        if self._timer is not None:
            if self._timer_at <= when:
                return
            self._timer.cancel()
        self._timer_at = when
        self._timer = self._loop.call_at(when, self._on_timer)

    def _on_timer(self) -> None:
        self._timer = None
        self._handle(self.session.handle_timer(self._loop.time()))
        self._arm_timer()

    def take_feedback(self) -> RobotFeedback | None:
        """Newest feedback newer than the one last returned, or None: no wait (what arrived
        in between is skipped, as in :meth:`next_feedback`)."""
        if not self._take_newer():
            return None
        assert self.latest is not None
        return self.latest.feedback

    async def next_feedback(self, timeout: float | None = None) -> RobotFeedback | None:
        """Newest feedback newer than the one last returned; ``None`` after ``timeout`` s.

        Feedback that arrived in between is skipped (newest wins).

        Raises:
            EgmClosedError: the endpoint is (or gets) closed.
        """
        if not await self._wait_newer(timeout):
            return None
        assert self.latest is not None
        return self.latest.feedback

    def send_command(self, **targets: Unpack[Targets]) -> bool:
        """Build (SI units) and send a command to the robot's source address.

        Returns False, sending nothing, if no robot has been heard yet or the endpoint is
        closed.

        Raises:
            ValueError: bad targets (see :meth:`SensorSession.build_command`).
        """
        peer = self.session.peer
        if peer is None or self._closed:
            return False
        data = self.session.build_command(self._loop.time(), **targets)
        return self._sendto(data, peer)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        super().close()


class EgmRobotEndpoint(_Endpoint[RobotSession]):
    """Robot side of one EGM channel (simulator, tests): sends feedback to the sensor's
    address and keeps the newest valid command (via a :class:`RobotSession`)."""

    def __init__(self, sensor_addr: Address, session: RobotSession) -> None:
        super().__init__(session)
        self.sensor_addr = sensor_addr
        self.latest: CommandReceived | None = None
        """Newest accepted command event."""

    @classmethod
    async def open(
        cls,
        sensor_addr: Address,
        local_port: int = 0,
        *,
        local_host: str = "0.0.0.0",
        session: RobotSession | None = None,
    ) -> Self:
        """Bind ``(local_host, local_port)``; feedback will be sent to ``sensor_addr``.

        Raises:
            OSError: the address cannot be bound.
        """
        ep = cls(sensor_addr, session if session is not None else RobotSession())
        await ep._bind((local_host, local_port))
        return ep

    @property
    def latest_command(self) -> SensorCommand | None:
        return self.session.latest_command

    def _datagram(self, data: bytes, addr: Address) -> None:
        self.received += 1
        for ev in self.session.receive_datagram(data, addr, self._loop.time()):
            if isinstance(ev, CommandReceived):
                self.latest = ev
                self._publish()

    def send_feedback(self, data: bytes) -> bool:
        """Send an encoded ``EgmRobot`` datagram (see :meth:`RobotSession.build_feedback`)."""
        return self._sendto(data, self.sensor_addr)

    async def next_command(self, timeout: float | None = None) -> SensorCommand | None:
        """Newest command newer than the one last returned; ``None`` after ``timeout`` s.

        Raises:
            EgmClosedError: the endpoint is (or gets) closed.
        """
        if not await self._wait_newer(timeout):
            return None
        assert self.latest is not None
        return self.latest.command
