"""Interpreter and scheduler set-up for the control loop, once start-up is over.

``prepare(RealtimeOptions.from_environ(os.environ))``, called in the loop's thread after the
models are built and the links, the recorder and zenoh are up:

- garbage collector: one full collection, then ``gc.freeze()`` (everything alive after
  start-up moves to the permanent generation, which later collections do not traverse), and
  no automatic collections at all: a young collection (up to 1.3 ms measured for generation
  1) would otherwise fall wherever an allocation trips it, between a feedback's arrival and
  its reply. ``Collector.after_cycle`` runs them instead once the reply is sent, on the same
  thresholds, and the full collection when the cell rests (between tasks).
- ``sys.setswitchinterval``: how long the loop waits for the GIL held by another thread (a
  zenoh callback) before it forces a switch (Python's default 5 ms is more than a cycle).
- optional, when the user grants it (``FORCEPLAN_RT_*``, see ``RealtimeOptions``):
  SCHED_FIFO for the loop's thread (with SCHED_RESET_ON_FORK, so child processes such as the
  recording writer run normally), ``mlockall`` (pages never swapped out; on-fault, so nothing
  is faulted in ahead), and the CPUs the loop's thread may run on. Each one that is not
  permitted is skipped with one log line; nothing here raises for lack of privilege.
- optional busy polling (``FORCEPLAN_RT_BUSY_POLL=1``, see ``busy_poll``): the loop never
  sleeps between robot cycles. A core that sleeps 4 ms between cycles comes back with cold
  caches (and, in a VM, a descheduled vCPU): each step then costs about twice its hot cost.
  It spends a whole core, so give it one of its own (``FORCEPLAN_RT_CPUS``, ``isolcpus``).

Linux scheduling calls with pid 0 act on the calling thread only: threads started before
``prepare`` keep their scheduling; threads the loop's thread starts afterwards inherit it.
The one exception is ``FORCEPLAN_RT_CPUS``: ``prepare`` moves the process's other threads,
and the child processes it is given (the recording writer), off the loop's CPUs.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import gc
import logging
import os
import resource
import sys
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Final

from forceplan.service.runtime.lockstep_spin import SpinMode

__all__ = ["Collector", "RealtimeOptions", "busy_poll", "prepare"]

log = logging.getLogger("forceplan.rt")

NO_FULL_COLLECTIONS: Final = 1 << 30  # generation-2 threshold: never reached
# At rest (no task, nothing owed) a full collection at most this often: tens of ms, while the
# robot holds still. A daemon that runs for weeks never lets cyclic garbage pile up.
FULL_AT_REST_PERIOD_S: Final = 60.0
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4  # Linux <sys/mman.h>


@dataclass(frozen=True)
class RealtimeOptions:
    """What ``prepare`` does. From the environment (``from_environ``):

    - ``FORCEPLAN_RT_PRIORITY``: SCHED_FIFO priority 1-99 for the loop (unset: normal);
    - ``FORCEPLAN_RT_CPUS``: CPUs for the loop, e.g. ``1`` or ``2,3`` or ``2-3``;
    - ``FORCEPLAN_RT_MLOCK``: ``1`` to lock the process's memory;
    - ``FORCEPLAN_RT_GC``: ``0`` to leave the garbage collector alone;
    - ``FORCEPLAN_RT_SWITCH_INTERVAL_US``: the GIL switch interval (default 1000 µs);
    - ``FORCEPLAN_RT_BUSY_POLL``: ``1`` to keep the loop polling instead of sleeping;
    - ``FORCEPLAN_RT_LOCKSTEP_SPIN``: between the cycles of a robot faster than any real
      one (a lockstep sim), ``auto`` (the default) polls while no other task waits for a
      CPU, ``1`` always, ``0`` never (see ``lockstep_spin.LockstepSpin``).
    """

    fifo_priority: int | None = None
    cpus: frozenset[int] | None = None
    lock_memory: bool = False
    freeze_gc: bool = True
    switch_interval_s: float | None = 1e-3
    busy_poll: bool = False
    lockstep_spin: SpinMode = "auto"

    @classmethod
    def from_environ(cls, env: Mapping[str, str]) -> RealtimeOptions:
        """Raises ValueError naming the variable for a value that does not parse, or the two
        for settings that do not go together."""
        priority = _int(env, "FORCEPLAN_RT_PRIORITY")
        if priority is not None and not 1 <= priority <= 99:
            raise ValueError(f"FORCEPLAN_RT_PRIORITY must be 1-99, got {priority}")
        interval_us = _int(env, "FORCEPLAN_RT_SWITCH_INTERVAL_US")
        if interval_us is not None and interval_us <= 0:
            raise ValueError(f"FORCEPLAN_RT_SWITCH_INTERVAL_US must be > 0, got {interval_us}")
        busy_poll = _flag(env, "FORCEPLAN_RT_BUSY_POLL", False)
        if busy_poll and priority is not None:
            raise ValueError(
                "FORCEPLAN_RT_BUSY_POLL=1 with FORCEPLAN_RT_PRIORITY: a SCHED_FIFO loop that never"
                " sleeps leaves the kernel's own threads on its CPU (ksoftirqd, which delivers"
                " datagrams) only what the real-time throttle takes back, 50 ms a second by"
                " default; set one of the two"
            )
        return cls(
            fifo_priority=priority,
            cpus=_cpus(env.get("FORCEPLAN_RT_CPUS", "")),
            lock_memory=_flag(env, "FORCEPLAN_RT_MLOCK", False),
            freeze_gc=_flag(env, "FORCEPLAN_RT_GC", True),
            switch_interval_s=1e-3 if interval_us is None else interval_us * 1e-6,
            busy_poll=busy_poll,
            lockstep_spin=_spin_mode(env.get("FORCEPLAN_RT_LOCKSTEP_SPIN", "")),
        )


def _int(env: Mapping[str, str], name: str) -> int | None:
    text = env.get(name, "").strip()
    if not text:
        return None
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"{name} must be an integer, got {text!r}") from None


_YES: Final = ("1", "true", "yes", "on")
_NO: Final = ("0", "false", "no", "off")


def _flag(env: Mapping[str, str], name: str, default: bool) -> bool:
    text = env.get(name, "").strip().lower()
    if not text:
        return default
    if text in _YES:
        return True
    if text in _NO:
        return False
    raise ValueError(f"{name} must be 0 or 1, got {text!r}")


def _spin_mode(text: str) -> SpinMode:
    text = text.strip().lower()
    if text in ("", "auto"):
        return "auto"
    if text in _YES:
        return "on"
    if text in _NO:
        return "off"
    raise ValueError(f"FORCEPLAN_RT_LOCKSTEP_SPIN must be auto, 0 or 1, got {text!r}")


def _cpus(text: str) -> frozenset[int] | None:
    text = text.strip()
    if not text:
        return None
    out: set[int] = set()
    try:
        for part in text.split(","):
            lo, sep, hi = part.strip().partition("-")
            out.update(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    except ValueError:
        raise ValueError(
            f"FORCEPLAN_RT_CPUS must be like '1', '2,3' or '2-3', got {text!r}"
        ) from None
    if not out or min(out) < 0:
        raise ValueError(f"FORCEPLAN_RT_CPUS must name CPUs >= 0, got {text!r}")
    return frozenset(out)


def prepare(options: RealtimeOptions, others: Iterable[int] = ()) -> list[str]:
    """Apply ``options`` to this process and the calling thread; one line per step, each
    also logged (what was done, or why it was skipped). With ``FORCEPLAN_RT_CPUS``, this
    process's other threads and the child processes ``others`` (the recording writer) move
    off the loop's CPUs onto the rest, so they never preempt it."""
    lines: list[str] = []
    allowed = _affinity()
    if options.freeze_gc:
        lines.append(_freeze_gc())
    if options.switch_interval_s is not None:
        sys.setswitchinterval(options.switch_interval_s)
        lines.append(f"GIL switch interval {options.switch_interval_s * 1e6:.0f} us")
    if options.cpus is not None:
        lines.append(_pin(options.cpus))
        if allowed is not None:
            lines.append(_keep_off(options.cpus, allowed, others))
    if options.lock_memory:
        lines.append(_lock_memory())
    if options.fifo_priority is not None:
        lines.append(_fifo(options.fifo_priority))
    if options.busy_poll:
        lines.append("busy polling: the loop does not sleep between cycles (a whole core)")
    for line in lines:
        log.info("rt: %s", line)
    return lines


async def busy_poll() -> None:
    """Yield to the event loop forever: with this task ready, each pass of the loop polls its
    sockets without a timeout, so the loop's thread never sleeps (cancel it to stop).

    Each pass also hands the core to any task the kernel woke on it (``sched_yield``; with
    nothing else ready it returns at once). Without it, the poll holds the core until the
    next scheduler tick, 4 ms at CONFIG_HZ=250, and that task may be ``ksoftirqd`` with a
    reply's delivery: one robot cycle (``bench/bench_busy_poll.py``)."""
    hand_over = getattr(os, "sched_yield", _nothing)
    while True:
        await asyncio.sleep(0)
        hand_over()


def _nothing() -> None:
    pass


def _freeze_gc() -> str:
    start = time.perf_counter()
    gc.collect()
    gc.freeze()
    gen0, gen1, _ = gc.get_threshold()
    gc.set_threshold(gen0, gen1, NO_FULL_COLLECTIONS)
    gc.disable()
    ms = (time.perf_counter() - start) * 1e3
    return (
        f"gc: {gc.get_freeze_count()} start-up objects frozen ({ms:.0f} ms), no automatic"
        f" collections (the loop collects after each reply, and the whole heap at rest)"
    )


class Collector:
    """The collections the interpreter no longer triggers by itself (``prepare`` with
    ``freeze_gc``), at the one point of a cycle where a pause costs no latency: after the
    reply is sent. Without ``freeze_gc`` it does nothing and Python collects as usual."""

    def __init__(self, enabled: bool, now: float) -> None:
        self.enabled = enabled
        self._last_full = now
        self.young = 0
        """Young collections run."""
        self.full = 0
        """Full collections run (at rest)."""
        self.young_over_1ms = 0
        self.longest_young_s = 0.0
        """A young collection over the gap to the next feedback delays it: how long they took."""

    def after_cycle(self, resting: bool, now: float) -> None:
        if not self.enabled:
            return
        gen0, gen1, _ = gc.get_threshold()
        count0, count1, _ = gc.get_count()
        if count0 >= gen0:  # what the interpreter would have done at its next allocation
            start = time.perf_counter()
            gc.collect(1 if count1 >= gen1 else 0)
            took = time.perf_counter() - start
            self.young += 1
            self.young_over_1ms += took > 1e-3
            self.longest_young_s = max(self.longest_young_s, took)
        if resting and now - self._last_full >= FULL_AT_REST_PERIOD_S:
            gc.collect()
            self._last_full = now
            self.full += 1

    def close(self) -> None:
        """The interpreter collects by itself again (a daemon run inside a longer process);
        what the collections after the replies took goes into the log."""
        if self.enabled:
            gc.enable()
            log.info("rt: %s", self.summary())

    def summary(self) -> str:
        longest = self.longest_young_s * 1e3
        return (
            f"gc: {self.young} young collections after replies ({self.young_over_1ms} over"
            f" 1 ms, the longest {longest:.2f} ms), {self.full} full at rest"
        )


def _pin(cpus: frozenset[int]) -> str:
    if not hasattr(os, "sched_setaffinity"):
        return "CPU affinity: not supported here, skipped"
    try:
        os.sched_setaffinity(0, cpus)
    except OSError as exc:
        return f"CPU affinity {sorted(cpus)}: not permitted ({exc.strerror}), skipped"
    return f"CPU affinity: loop thread on CPUs {sorted(os.sched_getaffinity(0))}"


def _affinity() -> set[int] | None:
    return os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None


def _keep_off(loop_cpus: frozenset[int], allowed: set[int], others: Iterable[int]) -> str:
    """Our other work (this process's other threads, child processes) onto the CPUs the loop
    does not use, out of those this process was given."""
    rest = allowed - loop_cpus
    if not rest:
        return "no CPU left besides the loop's: other threads and the writer left as they are"
    if _affinity() == allowed:
        return "the loop was not pinned: other threads and the writer left as they are"
    loop_thread = threading.get_native_id()
    threads = [int(tid) for tid in os.listdir("/proc/self/task") if int(tid) != loop_thread]
    moved = 0
    for pid in [*threads, *others]:
        try:
            os.sched_setaffinity(pid, rest)
            moved += 1
        except OSError:  # gone meanwhile, or not ours to move: it keeps its CPUs
            continue
    return f"{moved} other threads and processes moved to CPUs {sorted(rest)}, off the loop's"


def _lock_memory() -> str:
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if os.geteuid() != 0 and soft != resource.RLIM_INFINITY:
        # with MCL_FUTURE a limited RLIMIT_MEMLOCK would make later allocations fail
        return f"mlockall: RLIMIT_MEMLOCK is {soft} bytes, not unlimited (LimitMEMLOCK=), skipped"
    name = ctypes.util.find_library("c")
    if name is None:
        return "mlockall: no C library found, skipped"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
        err = ctypes.get_errno()
        return f"mlockall: not permitted ({os.strerror(err)}), skipped"
    return "mlockall: memory locked (current and future pages, on fault)"


def _fifo(priority: int) -> str:
    if not hasattr(os, "SCHED_FIFO"):
        return "SCHED_FIFO: not supported here, skipped"
    policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except OSError as exc:
        return (
            f"SCHED_FIFO {priority}: not permitted ({exc.strerror}; LimitRTPRIO= or"
            f" CAP_SYS_NICE), skipped"
        )
    return f"SCHED_FIFO priority {priority} for the loop thread (children reset on fork)"
