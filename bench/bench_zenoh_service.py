"""A stand-in daemon for tests and benches: serves a recording fake `ControlApi` over zenoh,
holds the liveliness tokens and publishes synthetic states at a fixed rate.

    python -m bench.bench_zenoh_service --connect tcp/127.0.0.1:7447 [--rate 250]
        [--duration S] [--user U --password P | --config F]

Prints `READY` once serving, and on exit (duration over, SIGTERM or SIGINT) one JSON line
`{"sent": N, "calls": [...]}`. Pacing uses absolute monotonic deadlines (`loop.call_at`).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import signal
import sys
from typing import Any

from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.service.remote.control_api import CommandRejected
from forceplan.service.remote.remote import serve_control

FORCE_LIMIT = 50.0


class RecordingApi:
    """A `ControlApi` that records accepted calls and refuses what a real daemon would."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []
        self.state = "idle"
        self.force_desired = 5.0

    def _record(self, name: str, arg: Any = None) -> None:
        self.calls.append((name, arg))

    def status(self) -> dict[str, Any]:
        return {
            "state": self.state,
            "force_desired": self.force_desired,
            "calls": [[n, a] for n, a in self.calls],
        }

    def start_task(self) -> None:
        if self.state not in ("idle", "done"):
            raise CommandRejected(f"cannot start while {self.state}")
        self._record("start_task")
        self.state = "track"

    def stop(self) -> None:
        self._record("stop")
        self.state = "done"

    def pause(self) -> None:
        if self.state != "track":
            raise CommandRejected(f"nothing to pause while {self.state}")
        self._record("pause")
        self.state = "paused"

    def resume(self) -> None:
        if self.state != "paused":
            raise CommandRejected(f"not paused (state {self.state})")
        self._record("resume")
        self.state = "track"

    def tare(self) -> None:
        if self.state in ("contact", "track", "paused"):
            raise CommandRejected(f"cannot tare in contact (state {self.state})")
        self._record("tare")

    def set_force(self, newtons: float) -> None:
        if abs(newtons) > FORCE_LIMIT:
            raise CommandRejected(f"{newtons:g} N is beyond the force limit {FORCE_LIMIT:g} N")
        self._record("set_force", newtons)
        self.force_desired = newtons

    def load_task(self, toml: str) -> None:
        if self.state not in ("idle", "done"):
            raise CommandRejected(f"cannot load a task while {self.state}")
        self._record("load_task", len(toml))

    def identify_load(self, tilt: float | None = None) -> None:
        if self.state not in ("idle", "done"):
            raise CommandRejected(f"cannot identify the load while {self.state}")
        self._record("identify_load", tilt)


async def serve(args: argparse.Namespace) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    settings = SessionSettings(
        connect=args.connect or (), config_path=args.config, user=args.user, password=args.password
    )
    api = RecordingApi()
    with (
        open_session(settings) as session,
        serve_control(
            api, loop, session, args.cell, (args.arm,), decimation=args.decimation
        ) as remote,
    ):
        print("READY", flush=True)
        start = loop.time()
        end = None if args.duration is None else start + args.duration
        if args.rate <= 0:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), None if end is None else end - start)
        step = 0
        while args.rate > 0 and not stop.is_set() and (end is None or loop.time() < end):
            now = loop.time()
            remote.publish(args.arm, _snapshot(now - start, api))
            step += 1
            # Absolute deadlines: no drift however long a step took.
            await asyncio.sleep(max(0.0, start + step / args.rate - loop.time()))
        sent = remote.publishers[args.arm].sent
    return {"sent": sent, "calls": [[n, a] for n, a in api.calls]}


def _snapshot(t: float, api: RecordingApi) -> dict[str, Any]:
    fz = api.force_desired + 0.2 * math.sin(2 * math.pi * t)
    return {
        "t": t,
        "state": api.state,
        "task": "fake",
        "force": [0.0, 0.0, fz, 0.0, 0.0, 0.0],
        "outer": True,
        "force_desired": [0.0, 0.0, api.force_desired, 0.0, 0.0, 0.0],
        "force_error": [0.0, 0.0, api.force_desired - fz, 0.0, 0.0, 0.0],
        "position": [0.9, 0.0, 0.5],
        "position_error": [1e-4 * math.cos(t), 1e-4 * math.sin(t), 0.0],
        "x_f": [0.0, 0.0, 1e-4],
        "fault": None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--connect", action="append")
    parser.add_argument("--config")
    parser.add_argument("--user")
    parser.add_argument("--password")
    parser.add_argument("--cell", default="cell1")
    parser.add_argument("--arm", default="rob1")
    parser.add_argument("--rate", type=float, default=250.0, help="control steps per s (0: none)")
    parser.add_argument("--decimation", type=int, default=1)
    parser.add_argument("--duration", type=float)
    args = parser.parse_args(argv)
    result = asyncio.run(serve(args))
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
