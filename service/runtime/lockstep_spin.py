"""Polling between the cycles of a lockstep simulator, while no other work waits for a core.

A simulator in lockstep sends its next feedback one step of its physics after our reply. A
core that sleeps through that step must be woken (on a VM: a halted vCPU, hundreds of µs) and
comes back with cold caches; one that polls answers at once. But a polling loop holds its
core: with other work on the machine (a test run beside it) the simulator and the recorder
then wait for a core, and on two shared cores the demo ran twice as slowly. So ``auto`` polls
only while the kernel's CPU pressure (Linux PSI, ``/proc/pressure/cpu``: the share of time in
which some task was ready to run and had no CPU) stays low, and backs off when it rises. Our
own cycle time cannot tell: polling costs little in its own cycles and much later, when the
others catch up.

A real-time robot (every 4 ms) never makes the loop poll.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Final, Literal

log = logging.getLogger("forceplan.rt")

SpinMode = Literal["off", "on", "auto"]

# A robot that streams faster than every 2 ms is a simulator in lockstep: EGM's fastest cycle
# is 4 ms.
FAST_PEER_GAP_S: Final = 0.002
WINDOW_CYCLES: Final = 200  # robot cycles per measured window (a fraction of a second)
# Polling starts when, sleeping, other tasks waited for a CPU less than LOW of the time; it
# stops when, polling, they waited more than HIGH. Measured (exp1 demo, two shared cores): 5-7 %
# polling and 3-5 % sleeping on a quiet machine (the recorder waking).
LOW_PRESSURE: Final = 0.10
HIGH_PRESSURE: Final = 0.25
MAX_BACKOFF_WINDOWS: Final = 64  # after repeated failed tries, try again at most this rarely
PSI_CPU: Final = Path("/proc/pressure/cpu")


def cpu_stall_seconds(path: Path = PSI_CPU) -> float | None:
    """Seconds, since boot, in which some task waited for a CPU; None without Linux PSI."""
    try:
        line = path.read_text().split("\n", 1)[0]  # "some avg10=.. avg60=.. avg300=.. total=µs"
        return int(line.rsplit("total=", 1)[1]) * 1e-6
    except (OSError, IndexError, ValueError):
        return None


class SpinChooser:
    """Whether to poll, from the CPU pressure over windows of the robot's cycles. Polling that
    raises the pressure stops, and is tried again after a back-off that doubles each time."""

    def __init__(
        self,
        stall_seconds: Callable[[], float | None] = cpu_stall_seconds,
        window: int = WINDOW_CYCLES,
    ) -> None:
        self.window = window
        self._stall_seconds = stall_seconds  # read at each window's end, never at construction
        self.available = True
        """False once the kernel did not say (it never polls then)."""
        self.spin = False
        """The mode for the coming cycles (poll when True)."""
        self.tries = 0
        """Times polling was started."""
        self.measured = {False: [0.0, 0.0], True: [0.0, 0.0]}
        """By mode (polling: True), the seconds measured and the CPU stall seconds in them."""
        self._start: tuple[float, float] | None = None  # (arrival, stall seconds) of a window
        self._cycles = 0
        self._backoff = 1  # windows to sleep through before polling is tried again
        self._slept = 0

    def saw(self, arrival: float) -> None:
        """One cycle: the newest feedback's arrival (`time.perf_counter()`)."""
        if not self.available:
            return
        self._cycles += 1
        if self._start is not None and self._cycles < self.window:
            return
        stall = self._stall_seconds()
        if stall is None:
            self.available, self.spin = False, False
            return
        start, self._start, self._cycles = self._start, (arrival, stall), 0
        if start is not None and arrival > start[0]:
            elapsed, stalled = arrival - start[0], stall - start[1]
            self.measured[self.spin][0] += elapsed
            self.measured[self.spin][1] += stalled
            self._window_done(stalled / elapsed)

    def _window_done(self, pressure: float) -> None:
        if self.spin:
            if pressure > HIGH_PRESSURE:
                self.spin, self._slept = False, 0
                self._backoff = min(2 * self._backoff, MAX_BACKOFF_WINDOWS)
                log.debug("lockstep: CPU pressure %.0f %% while polling: sleeping", pressure * 100)
            else:
                self._backoff = 1
            return
        self._slept += 1
        if self._slept >= self._backoff and pressure < LOW_PRESSURE:
            self.spin = True
            self.tries += 1


class LockstepSpin:
    """Poll, instead of sleeping, for the next feedback of a robot faster than any real one,
    always (``on``), never (``off``) or while no other task waits for a CPU (``auto``,
    `SpinChooser`)."""

    def __init__(self, mode: SpinMode, chooser: SpinChooser | None = None) -> None:
        self.mode = mode
        self.chooser = chooser or SpinChooser()
        self._newest: float | None = None
        self.spin_s = 0.0
        """How long the next wait polls: up to two of the last gaps, at most 2 ms."""
        self.cycles = 0
        self.fast = 0
        """Cycles (of `cycles`) at a lockstep sim's pace."""
        self.polled = 0
        """Cycles (of `cycles`) whose wait for the next feedback polled."""

    def saw(self, arrival: float) -> None:
        """The newest feedback's arrival (`time.perf_counter()`), once per cycle."""
        gap = 0.0 if self._newest is None else arrival - self._newest
        self._newest = arrival
        fast = 0.0 < gap < FAST_PEER_GAP_S
        if self.mode == "auto":
            self.chooser.saw(arrival)
        wanted = self.mode == "on" or (self.mode == "auto" and self.chooser.spin)
        self.spin_s = min(2.0 * gap, FAST_PEER_GAP_S) if fast and wanted else 0.0
        self.cycles += 1
        self.fast += fast
        self.polled += self.spin_s > 0.0

    async def until_arrival(self, newest: Callable[[], float | None]) -> bool:
        """Yield to the loop (which then polls its sockets without sleeping) until `newest()`
        reports an arrival after the one last seen (True), or `spin_s` has passed (False)."""
        if self.spin_s <= 0.0:
            return False
        seen, until = self._newest, time.perf_counter() + self.spin_s
        while time.perf_counter() < until:
            arrival = newest()
            if arrival is not None and arrival != seen:
                return True
            await asyncio.sleep(0)
        return False

    def log_summary(self) -> None:
        if line := self.summary():
            log.info("%s", line)

    def summary(self) -> str | None:
        """One line for the exit log: after a lockstep run (auto), or when the loop polled."""
        if not self.polled and (self.mode != "auto" or not self.fast):
            return None
        line = f"lockstep: polled between {self.polled} of {self.cycles} cycles ({self.mode}"
        if self.mode != "auto":
            return line + ")"
        pressure = {
            mode: f"{stalled / seconds:.0%}" if seconds else "n/a"
            for mode, (seconds, stalled) in self.chooser.measured.items()
        }
        return (
            f"{line}, {self.chooser.tries} tries; CPU pressure {pressure[True]} polling, "
            f"{pressure[False]} sleeping)"
        )
