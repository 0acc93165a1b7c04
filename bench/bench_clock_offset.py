"""How far off the offset between CLOCK_MONOTONIC and CLOCK_REALTIME can be read, with a busy
process on the same core: two plain reads against `forceplan.adapters.clocks`' bracketed one.

    .venv/bin/python bench/bench_clock_offset.py [--reads 2000000] [--cpu 0] [--no-load]

The sim and the daemon put the kernel's receive stamps (CLOCK_REALTIME) onto the monotonic
clock of their send and arrival times with this offset. A process preempted between the two
reads gets an offset off by as long as it was away, and every stamp converted with it moves by
as much. The offset itself does not move here (no NTP step in a few seconds), so each reading's
distance from the median of its method is its error.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Callable

from common import machine

from forceplan.adapters.clocks import monotonic_minus_realtime_ns

THRESHOLDS_US = (10, 100, 1000)


def _plain_ns() -> int:
    return time.monotonic_ns() - time.time_ns()


def _errors(read: Callable[[], int], n: int) -> list[int]:
    values = sorted(read() for _ in range(n))
    median = values[n // 2]
    return sorted(abs(v - median) for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reads", type=int, default=2_000_000)
    parser.add_argument("--cpu", type=int, default=0)
    parser.add_argument("--no-load", action="store_true", help="no busy process on the core")
    args = parser.parse_args()
    os.sched_setaffinity(0, {args.cpu})
    load = None
    if not args.no_load:
        busy = [sys.executable, "-c", "while True: pass"]
        load = subprocess.Popen(["taskset", "-c", str(args.cpu), *busy])
    load_text = "none" if load is None else "a busy process"
    print(f"machine: {machine()}; CPU {args.cpu}, beside it: {load_text}")
    try:
        for name, read in (
            ("two plain reads", _plain_ns),
            ("bracketed", monotonic_minus_realtime_ns),
        ):
            start = time.perf_counter()
            errors = _errors(read, args.reads)
            took = (time.perf_counter() - start) / args.reads * 1e9
            over = "  ".join(
                f"off by > {us} us: {sum(e > us * 1000 for e in errors)}" for us in THRESHOLDS_US
            )
            worst = errors[-1] / 1000
            print(
                f"{name:16s} {args.reads} readings ({took:.0f} ns each)  {over}"
                f"  worst {worst:.0f} us"
            )
    finally:
        if load is not None:
            load.kill()


if __name__ == "__main__":
    main()
