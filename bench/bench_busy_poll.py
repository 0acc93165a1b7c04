"""What a busy-polling loop costs the other tasks of its core: how late a task woken there runs.

    .venv/bin/python bench/bench_busy_poll.py [--seconds 10] [--cpu 1] [--rounds 2]

The daemon's loop with FORCEPLAN_RT_BUSY_POLL=1 never sleeps. A task the kernel wakes on its
core (ksoftirqd, which may hold a reply's delivery) then runs only when the scheduler takes the
core from the loop: at once, or at the next tick (4 ms at CONFIG_HZ=250). This runs, on one
CPU, a uvloop polling loop (the daemon's `busy_poll`, or a plain one that never hands the core
over) and a task that sleeps 5 ms over and over, and prints how late that task woke.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import time

from common import machine

from forceplan.service.runtime.rt import busy_poll

SLEEP_S = 0.005


async def _plain_poll() -> None:
    while True:
        await asyncio.sleep(0)


def _poll(variant: str, cpu: int, seconds: float) -> None:
    import uvloop

    os.sched_setaffinity(0, {cpu})

    async def main() -> None:
        spinner = asyncio.create_task(busy_poll() if variant == "busy_poll" else _plain_poll())
        await asyncio.sleep(seconds)
        spinner.cancel()

    uvloop.run(main())


def _wake_lateness(cpu: int, seconds: float) -> list[float]:
    os.sched_setaffinity(0, {cpu})
    late = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        start = time.monotonic()
        time.sleep(SLEEP_S)
        late.append(time.monotonic() - start - SLEEP_S)
    return sorted(late)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--cpu", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--poll", choices=("busy_poll", "plain"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.poll:
        _poll(args.poll, args.cpu, args.seconds)
        return
    print(f"machine: {machine()}; the loop and the sleeper both on CPU {args.cpu}")
    everywhere = os.sched_getaffinity(0)
    for _ in range(args.rounds):
        for variant in ("plain", "busy_poll"):
            command = [sys.executable, __file__, "--poll", variant, "--cpu", str(args.cpu)]
            loop = subprocess.Popen([*command, "--seconds", str(args.seconds + 1.0)])
            time.sleep(0.5)  # the loop is polling
            late = _wake_lateness(args.cpu, args.seconds)
            os.sched_setaffinity(0, everywhere)
            loop.wait()
            n = len(late)
            over = sum(x > 1e-3 for x in late)
            print(
                f"{variant:10s} wakes {n:5d}  late p50 {late[n // 2] * 1e6:6.0f} us"
                f"  p99 {late[int(n * 0.99)] * 1e6:6.0f} us  max {late[-1] * 1e6:6.0f} us"
                f"  over 1 ms {over}"
            )


if __name__ == "__main__":
    main()
