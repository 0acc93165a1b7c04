"""The sim's main loop: real time (monotonic absolute deadlines) or lockstep, same sockets.

Each cycle: take the newest command per arm, advance the physics one cycle, send every arm's
feedback (same cycle, one channel per arm), then wait:
- real time: until the next absolute deadline t0 + k·cycle (no drift; if more than 10 cycles
  behind, the schedule is re-based and the overrun counted);
- lockstep: until every arm's channel has received a datagram since its feedback was sent,
  or `lockstep_timeout_s` of wall time has passed (then the cycle advances anyway; for an arm
  that answered its last `STREAK_CYCLES` cycles, `lockstep_stall_s`: a stalled sensor on a
  loaded machine does not change the run, a silent one costs one long wait). For the
  first `lockstep_spin_s` it busy-polls the sockets instead of sleeping in select: on a VM an
  idle vCPU takes ~100–200 µs to wake, more than a whole simulated cycle costs. An arm whose
  sensor left `SILENT_CYCLES` cycles in a row unanswered is not waited for until it answers
  again, and with no arm answering the cycle keeps real time: a sensor that died or whose
  channel was cut does not slow the world to one cycle per timeout (the other arm, and the
  object it holds, go on).
Time inside the cell is simulated time; EGM `tm` is simulated milliseconds.

`ReplyStats` (optional) gets every feedback's send time and every reply's arrival time, in
both modes: the robot-side reply latency and the cycles left unanswered.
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
from forceplan.sim_robot.reply_stats import ReplyStats
from forceplan.sim_robot.transport import Received, RobotTransport

SILENT_CYCLES = 5  # lockstep: unanswered cycles in a row before an arm is not waited for
STREAK_CYCLES = 10  # lockstep: answered cycles in a row before a reply is waited for long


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
    replies: ReplyStats | None = None,
    on_cycle: Callable[[], None] | None = None,
) -> RunStats:
    """`on_cycle` (hook, issue 13: the Net F/T boxes) runs after each cycle's physics and
    before its feedback is sent."""
    stats = RunStats()
    io = _Io(cell, transport, stopper, replies)
    cycle = cell.cycle_s
    end_cycle = None if duration_s is None else round(duration_s / cycle)
    utilization = 0.0
    wall0 = time.monotonic()
    t0 = wall0
    k = 0
    io.send_all(utilization)
    while not io.stopping():
        if end_cycle is not None and cell.cycle >= end_cycle:
            break
        # ------------------------------------------------------------- wait
        if lockstep and io.answering():
            sim = cell.cfg.sim
            timeout = sim.lockstep_stall_s if io.in_streak() else sim.lockstep_timeout_s
            if not io.wait_for_replies(sim.lockstep_spin_s, timeout):
                stats.lockstep_timeouts += 1
            io.count_silence()
        elif lockstep:  # nobody answers: real time until somebody does
            io.wait_until(time.monotonic() + cycle)
            io.count_silence()
        else:
            k += 1
            deadline = t0 + k * cycle
            io.wait_until(deadline)
            if time.monotonic() - deadline > 10 * cycle:
                stats.overruns += 1
                t0 = time.monotonic() - k * cycle
        if io.stopping():
            break
        # ------------------------------------------------------------- step and send
        busy0 = time.monotonic()
        io.take(transport.poll(cell.t))
        for i, cmd in enumerate(io.pending):
            if cmd is not None:
                cell.accept(i, cmd)
        for i in cell.step_cycle():
            transport.restart(i)
        if on_cycle is not None:
            on_cycle()
        io.send_all(utilization)
        busy = time.monotonic() - busy0
        stats.busy_s += busy
        utilization = min(100.0, 100.0 * busy / cycle)
        stats.cycles += 1
    stats.wall_s = time.monotonic() - wall0
    return stats


class _Io:
    """The runner's side of the transport within one cycle: what came in since the last send
    (newest command per arm, who replied), waiting for it, and the reply statistics."""

    def __init__(
        self,
        cell: Cell,
        transport: RobotTransport,
        stopper: Stopper | None,
        replies: ReplyStats | None,
    ) -> None:
        self.cell = cell
        self.transport = transport
        self.stopper = stopper
        self.replies = replies
        fds = transport.fileno_list()
        self.wait_fds = [*fds, stopper.fileno()] if stopper else fds
        n = len(cell.arms)
        self.pending: list[Command | None] = [None] * n
        self.replied = [False] * n
        self.unanswered = [0] * n  # lockstep: cycles in a row without a reply, per arm
        self.answered = [0] * n  # lockstep: cycles in a row with a reply, per arm

    def stopping(self) -> bool:
        return self.stopper is not None and self.stopper.stop

    def send_all(self, utilization: float) -> None:
        """Every arm's feedback; a new cycle of replies begins."""
        cell, replies = self.cell, self.replies
        for i in range(len(cell.arms)):
            sent = self.transport.send(i, cell.feedback(i), cell.t, utilization)
            if replies is not None:
                done = time.monotonic()
                replies.sent(i, done if sent is None else sent, cell.t, handed_over=done)
            self.pending[i] = None
            self.replied[i] = False

    def answering(self) -> bool:
        return any(n < SILENT_CYCLES for n in self.unanswered)

    def in_streak(self) -> bool:
        """Some arm answered each of the last STREAK_CYCLES cycles: a late reply from it is a
        stalled sensor (a loaded machine), not a silent one. (A sensor that answers only now
        and then never builds a streak: it costs the short wait, as before.)"""
        return any(n >= STREAK_CYCLES for n in self.answered)

    def count_silence(self) -> None:
        self.unanswered = [
            0 if r else n + 1 for r, n in zip(self.replied, self.unanswered, strict=True)
        ]
        self.answered = [
            n + 1 if r else 0 for r, n in zip(self.replied, self.answered, strict=True)
        ]

    def _all_answered(self) -> bool:
        return all(
            r or n >= SILENT_CYCLES for r, n in zip(self.replied, self.unanswered, strict=True)
        )

    def wait_for_replies(self, spin_s: float, timeout_s: float) -> bool:
        """Lockstep: until every answering arm replied (True), or `timeout_s` of wall time
        (False). The first `spin_s` busy-poll: no sleep/wake-up latency."""
        now = time.monotonic()
        deadline, spin_until = now + timeout_s, now + spin_s
        while not self._all_answered():
            if time.monotonic() < spin_until:
                self.take(self.transport.poll(self.cell.t))
                continue
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            if self._wait_and_poll(left):
                return True
        return True

    def wait_until(self, deadline: float) -> None:
        """Real time: take what comes until the absolute (monotonic) deadline."""
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or self._wait_and_poll(left):
                return

    def _wait_and_poll(self, timeout: float) -> bool:
        """Sleep until a datagram (or a signal) arrives or `timeout` s pass, then take what
        came. True when the stopper asks to stop."""
        ready, _, _ = select.select(self.wait_fds, [], [], timeout)
        if self.stopper and self.stopper.fileno() in ready:
            self.stopper.drain()
            if self.stopper.stop:
                return True
        self.take(self.transport.poll(self.cell.t))
        return False

    def take(self, got: Received) -> None:
        """Keep the newest command per arm (a later one overwrites) until the cycle's step,
        and note who replied (and when, for the reply statistics)."""
        for i, cmd in enumerate(got.commands):
            if cmd is not None:
                self.pending[i] = cmd
            if got.replied[i]:
                self.replied[i] = True
        replies = self.replies
        if replies is None:
            return
        if got.arrivals:
            for arm, at in got.arrivals:
                replies.arrived(arm, at)
        elif any(got.replied):
            now = time.monotonic()
            for i, new in enumerate(got.replied):
                if new:
                    replies.arrived(i, now)
