"""The kernel's receive stamps (CLOCK_REALTIME) onto CLOCK_MONOTONIC, the clock that every
process here stamps its sends and arrivals with.

The offset between the two clocks is read with the realtime clock between two monotonic reads,
keeping the try whose two monotonic reads lie closest together. Two plain reads
(``monotonic() - time()``) are off by as long as the process was away between them: a vCPU
the hypervisor took, another task on the core. Measured on this project's CI machine kind with
a second busy process on the core (`bench/bench_clock_offset.py`), 33 of 2 million such pairs
were off by over 1 ms, the worst by 4 ms, against 9 µs at worst for the bracketed reading. A
reply that came in time then looks as if it came before its feedback was sent, and is counted
missed.
"""

from __future__ import annotations

import time
from typing import Final

__all__ = ["monotonic_minus_realtime_ns", "realtime_to_monotonic"]

_TRIES: Final = 4
_TIGHT_NS: Final = 20_000  # two monotonic reads this close held no preemption worth naming


def monotonic_minus_realtime_ns() -> int:
    """CLOCK_MONOTONIC − CLOCK_REALTIME now, in ns, from the tightest of a few bracketed
    reads (the first whose monotonic reads lie within 20 µs; a handful of clock reads)."""
    best_gap, best = -1, 0
    for _ in range(_TRIES):
        before = time.monotonic_ns()
        real = time.time_ns()
        after = time.monotonic_ns()
        gap = after - before
        if best_gap < 0 or gap < best_gap:
            best_gap, best = gap, before + gap // 2 - real
        if gap <= _TIGHT_NS:
            break
    return best


def realtime_to_monotonic(sec: int, nsec: int, offset_ns: int | None = None) -> float:
    """A CLOCK_REALTIME stamp (``struct timespec``) on the monotonic clock, in s. Pass the
    `offset_ns` of :func:`monotonic_minus_realtime_ns` to convert a batch with one reading."""
    if offset_ns is None:
        offset_ns = monotonic_minus_realtime_ns()
    return (sec * 1_000_000_000 + nsec + offset_ns) * 1e-9
