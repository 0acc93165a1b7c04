"""Command round trip through a router: client process -> router -> daemon -> back.

    .venv/bin/python bench/bench_zenoh_commands.py [--count 2000] [--rate 250]

The stand-in daemon (its own process) also publishes states at --rate while serving, like a
running daemon. This process is the client; prints p50/p90/p99/max per command in ms.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from forceplan.adapters.zenoh.config import SessionSettings, open_session  # noqa: E402
from forceplan.service.remote.client import ControlClient  # noqa: E402
from tests.integration.zenoh_procs import free_port, spawn, stop  # noqa: E402


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--rate", type=float, default=250.0)
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = spawn(["forceplan.service.remote.cli_zenoh", "router", "--listen", endpoint])
    service = spawn(["bench.bench_zenoh_service", "--connect", endpoint, "--rate", str(args.rate)])
    worst_p99 = 0.0
    try:
        with open_session(SessionSettings(connect=[endpoint])) as session:
            client = ControlClient(session, "cell1")
            for _ in range(50):  # warm up routes
                client.status()
            for name, fields in (("status", None), ("set_force", {"newtons": 5.0})):
                times: list[float] = []
                failures = 0
                for _ in range(args.count):
                    start = time.perf_counter()
                    reply = client.call(name, fields)
                    times.append((time.perf_counter() - start) * 1000.0)
                    failures += not reply["ok"]
                p99 = _pct(times, 0.99)
                worst_p99 = max(worst_p99, p99)
                print(f"{name:10s} n={len(times)} failures={failures} "
                      f"p50={statistics.median(times):.2f} p90={_pct(times, 0.9):.2f} "
                      f"p99={p99:.2f} max={max(times):.2f} ms")  # fmt: skip
    finally:
        stop(service)
        stop(router)
    return 0 if worst_p99 < 10.0 else 1


if __name__ == "__main__":
    sys.exit(main())
