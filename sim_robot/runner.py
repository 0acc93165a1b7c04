"""The sim's main loop: real time (monotonic absolute deadlines) or lockstep, same sockets.

Each cycle: take the newest command per arm, advance the physics one cycle, send every arm's
feedback (same cycle, one channel per arm), then wait:
- real time: until the next absolute deadline t0 + k·cycle (no drift; if more than 10 cycles
  behind, the schedule is re-based and the overrun counted);
- lockstep: until every arm's channel has received a datagram since its feedback was sent,
  or `lockstep_timeout_s` of wall time has passed (then the cycle advances anyway). For the
  first `lockstep_spin_s` it busy-polls the sockets instead of sleeping in select: on a VM an
  idle vCPU takes ~100–200 µs to wake, more than a whole simulated cycle costs.
Time inside the cell is simulated time; EGM `tm` is simulated milliseconds.
"""

from __future__ import annotations

import select
import signal
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import FrameType

from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.motion import Command
from forceplan.sim_robot.transport import RobotTransport


@dataclass
class RunStats:
    cycles: int = 0
    overruns: int = 0
    lockstep_timeouts: int = 0
    wall_s: float = 0.0
    busy_s: float = 0.0
    extra: dict[str, int] = field(default_factory=dict)


class Stopper:
    """SIGINT/SIGTERM set a flag and wake the select (self-pipe); restored on close."""

    def __init__(self) -> None:
        self.stop = False
        self._r, self._w = socket.socketpair()
        self._r.setblocking(False)
        self._w.setblocking(False)
        self._old: dict[int, object] = {}
        self._old_fd = -1
        try:  # only possible in the main thread; elsewhere the caller stops us via `stop`
            self._old_fd = signal.set_wakeup_fd(self._w.fileno())
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        except ValueError:
            pass

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.stop = True

    def fileno(self) -> int:
        return self._r.fileno()

    def drain(self) -> None:
        try:
            while self._r.recv(64):
                pass
        except BlockingIOError:
            pass

    def close(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        if self._old:
            signal.set_wakeup_fd(self._old_fd)
        self._r.close()
        self._w.close()


def run(
    cell: Cell,
    transport: RobotTransport,
    *,
    lockstep: bool,
    duration_s: float | None,
    stopper: Stopper | None = None,
    on_cycle: Callable[[], None] | None = None,
) -> RunStats:
    """`on_cycle` (hook, issue 13: the Net F/T boxes) runs after each cycle's physics and
    before its feedback is sent."""
    stats = RunStats()
    n = len(cell.arms)
    fds = transport.fileno_list()
    wait_fds = [*fds, stopper.fileno()] if stopper else fds
    cycle = cell.cycle_s
    end_cycle = None if duration_s is None else round(duration_s / cycle)
    lock_to = cell.cfg.sim.lockstep_timeout_s
    spin = cell.cfg.sim.lockstep_spin_s
    utilization = 0.0
    wall0 = time.monotonic()
    t0 = wall0
    k = 0
    for i in range(n):
        transport.send(i, cell.feedback(i), cell.t, utilization)
    while not (stopper and stopper.stop):
        if end_cycle is not None and cell.cycle >= end_cycle:
            break
        # ------------------------------------------------------------- wait
        replied = [False] * n
        pending: list[Command | None] = [None] * n
        if lockstep:
            now = time.monotonic()
            deadline = now + lock_to
            spin_until = now + spin
            while not all(replied):
                if time.monotonic() < spin_until:  # busy-poll: no sleep/wake-up latency
                    got = transport.poll(cell.t)
                    _merge(pending, got.commands, replied, got.replied)
                    continue
                left = deadline - time.monotonic()
                if left <= 0:
                    stats.lockstep_timeouts += 1
                    break
                if _wait_and_poll(transport, wait_fds, left, stopper, cell.t, pending, replied):
                    break
        else:
            k += 1
            deadline = t0 + k * cycle
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                if _wait_and_poll(transport, wait_fds, left, stopper, cell.t, pending, replied):
                    break
            if time.monotonic() - deadline > 10 * cycle:
                stats.overruns += 1
                t0 = time.monotonic() - k * cycle
        if stopper and stopper.stop:
            break
        # ------------------------------------------------------------- step and send
        busy0 = time.monotonic()
        got = transport.poll(cell.t)
        _merge(pending, got.commands, replied, got.replied)
        for i, cmd in enumerate(pending):
            if cmd is not None:
                cell.accept(i, cmd)
        for i in cell.step_cycle():
            transport.restart(i)
        if on_cycle is not None:
            on_cycle()
        for i in range(n):
            transport.send(i, cell.feedback(i), cell.t, utilization)
        busy = time.monotonic() - busy0
        stats.busy_s += busy
        utilization = min(100.0, 100.0 * busy / cycle)
        stats.cycles += 1
    stats.wall_s = time.monotonic() - wall0
    return stats


def _wait_and_poll(
    transport: RobotTransport,
    wait_fds: list[int],
    timeout: float,
    stopper: Stopper | None,
    now: float,
    pending: list[Command | None],
    replied: list[bool],
) -> bool:
    """Sleep until a datagram (or a signal) arrives or `timeout` s pass, then take what came.
    True when the stopper asks to stop."""
    ready, _, _ = select.select(wait_fds, [], [], timeout)
    if stopper and stopper.fileno() in ready:
        stopper.drain()
        if stopper.stop:
            return True
    got = transport.poll(now)
    _merge(pending, got.commands, replied, got.replied)
    return False


def _merge(
    pending: list[Command | None],
    commands: list[Command | None],
    replied: list[bool],
    new: list[bool],
) -> None:
    """Keep the newest command per arm (a later one overwrites) until the cycle's step."""
    for i, cmd in enumerate(commands):
        if cmd is not None:
            pending[i] = cmd
        if new[i]:
            replied[i] = True
