"""How much of a 250 Hz state stream `forceplan client watch` receives, through a router.

    .venv/bin/python bench/bench_zenoh_watch.py [--duration 60] [--rate 250]

Three processes on loopback: `forceplan router`, a stand-in daemon publishing states
(bench_zenoh_service), and `client watch --count-only`. Prints published, received, ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.integration.zenoh_procs import free_port, last_json, spawn, stop  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=250.0)
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    router = spawn(["forceplan.service.remote.cli_zenoh", "router", "--listen", endpoint])
    try:
        watch = subprocess.Popen(
            [sys.executable, "-m", "forceplan.service.remote.cli_zenoh", "client",
             "--connect", endpoint,
             "watch", "--duration", str(args.duration + 4.0), "--count-only"],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        service = spawn(["bench.bench_zenoh_service", "--connect", endpoint,
                         "--rate", str(args.rate), "--duration", str(args.duration)])  # fmt: skip
        service.wait(timeout=args.duration + 60)
        published = int(str(last_json(stop(service))["sent"]))
        out, _ = watch.communicate(timeout=args.duration + 60)
    finally:
        stop(router)
    summary = json.loads(out.strip().splitlines()[-1])
    arm = summary["arms"].get("rob1", {"received": 0, "missing": 0})
    ratio = arm["received"] / published if published else 0.0
    received, gaps = arm["received"], arm["missing"]
    print(f"rate {args.rate:g} Hz, {args.duration:g} s: published {published}, "
          f"received {received}, gaps {gaps}, ratio {100 * ratio:.3f} %")  # fmt: skip
    return 0 if ratio >= 0.999 else 1


if __name__ == "__main__":
    sys.exit(main())
