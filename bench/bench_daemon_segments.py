"""Where a daemon cycle's time goes, against a real-time sim: the reply's parts, per cycle.

    .venv/bin/python bench/bench_daemon_segments.py [--config configs/exp1_rigid_circle_250hz.toml]
        [--duration 30] [--rate 250]

The daemon runs in this process (wrapped at its own seams, nothing else changed), the sim in
its own (`forceplan sim ... --stats`, real time). Printed per cycle, p50/p99/max:

- `wake`: from the feedback's arrival in the link (decoded and accepted) to the step's start:
  the event loop waking the daemon's task;
- `step`: the cell's step (sensing, phase, law, IK, limits);
- `send`: the target onto the socket (encode included);
- the sim's reply latency (from sending feedback to the first reply's arrival), which adds the
  kernel's two hops and the datagram's decode to the three;
- every garbage collection (`gc.callbacks`): how many, by generation, how long, and how many
  fell between a step's start and its reply's send. Run it once with FORCEPLAN_RT_GC=0
  (Python's own collections, wherever an allocation trips them) to compare.

Set FORCEPLAN_RT_BUSY_POLL=1 to measure the loop polling instead of sleeping. A core that sleeps
between 4 ms cycles comes back cold: each segment then costs about twice its hot-loop figure
(compare `bench_ik.py` and `bench_egm_codec.py`).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from common import REPO, machine

from forceplan.service.config import load_experiment
from forceplan.service.processes import free_udp_port
from forceplan.service.runtime.daemon import Daemon, DaemonOptions

T = TypeVar("T")


def timed(samples: list[float], function: Callable[..., T]) -> Callable[..., T]:
    def wrapper(*args: Any, **kwargs: Any) -> T:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            samples.append(time.perf_counter() - start)

    return wrapper


class Collections:
    """Each garbage collection (gc.callbacks): generation, duration, and whether it fell
    inside a reply (between a step's start and the send of its target)."""

    def __init__(self) -> None:
        self.in_reply = False
        self.looping = False  # the start-up's collection and freeze are not the loop's
        self.seen: list[tuple[int, float, bool]] = []
        self._start = (0.0, False)
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict[str, int]) -> None:
        if not self.looping:
            return
        if phase == "start":
            self._start = (time.perf_counter(), self.in_reply)
        else:
            began, in_reply = self._start
            self.seen.append((info["generation"], time.perf_counter() - began, in_reply))

    def close(self) -> None:
        gc.callbacks.remove(self._callback)

    def summary(self) -> str:
        if not self.seen:
            return "gc: no collection"
        by_generation = [sum(1 for g, _, _ in self.seen if g == n) for n in range(3)]
        inside = [d for _, d, in_reply in self.seen if in_reply]
        longest = max(d for _, d, _ in self.seen) * 1e6
        worst_inside = f", the longest {max(inside) * 1e6:.0f} us" if inside else ""
        return (
            f"gc: {len(self.seen)} collections (generation 0/1/2: "
            f"{'/'.join(map(str, by_generation))}), longest {longest:.0f} us; "
            f"{len(inside)} inside a reply{worst_inside}"
        )


def instrument(daemon: Daemon, collections: Collections) -> dict[str, list[float]]:
    """Wrap the cell's step and each link's send; `wake` from the newest arrival."""
    segments: dict[str, list[float]] = {"wake": [], "step": [], "send": []}
    step = timed(segments["step"], daemon.cell.step)
    links = list(daemon.links.values())

    def woken_step(states: Any) -> Any:
        collections.in_reply = collections.looping = True
        arrivals = [a for a in (link.arrival_time() for link in links) if a is not None]
        if arrivals:
            segments["wake"].append(time.perf_counter() - max(arrivals))
        return step(states)

    def sent(send: Callable[[Any], bool]) -> Callable[[Any], bool]:
        def wrapper(target: Any) -> bool:
            try:
                return send(target)
            finally:
                collections.in_reply = False

        return wrapper

    daemon.cell.step = woken_step  # type: ignore[method-assign]
    for link in links:
        link.send = sent(timed(segments["send"], link.send))  # type: ignore[method-assign,assignment]
    return segments


def run_sim(config: Path, port: int, duration: float, stats: Path, daemon: Daemon) -> None:
    time.sleep(2.0)  # the daemon's links up
    command = [sys.executable, "-m", "forceplan.sim_robot", str(config), "--seed", "1"]
    command += ["--sensor", f"127.0.0.1:{port}", "--duration", str(duration)]
    command += ["--stats", str(stats)]
    subprocess.run(command, cwd=REPO, capture_output=True, text=True, check=False)
    daemon.request_shutdown()


def row(name: str, seconds: list[float]) -> str:
    us = np.asarray(seconds) * 1e6
    p50, p99 = np.percentile(us, (50, 99))
    return f"{name:8s} n {len(us):6d}  p50 {p50:7.1f} us  p99 {p99:7.1f} us  max {us.max():8.1f} us"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--config", type=Path, default=REPO / "configs/exp1_rigid_circle_250hz.toml"
    )
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--rate", type=float, default=250.0)
    args = parser.parse_args()
    config = load_experiment(args.config)
    port = free_udp_port()
    with tempfile.TemporaryDirectory(prefix="forceplan-segments-") as tmp:
        out = Path(tmp)
        options = DaemonOptions(out_dir=out, port=port, outer_rate_hz=args.rate)
        daemon = Daemon(config, options)
        collections = Collections()
        segments = instrument(daemon, collections)
        stats = out / "stats.json"
        sim = threading.Thread(
            target=run_sim, args=(args.config, port, args.duration, stats, daemon), daemon=True
        )
        sim.start()
        import uvloop

        uvloop.run(daemon.run())
        sim.join(timeout=30)
        collections.close()
        arms = json.loads(stats.read_text())["arms"]
    print(f"machine: {machine()}")
    print(f"{args.config.name}, real time, {args.duration:g} s, daemon at {args.rate:g} Hz")
    print(f"garbage collector: {'Python' if os.environ.get('FORCEPLAN_RT_GC') == '0' else 'rt'}")
    for name, samples in segments.items():
        print(row(name, samples))
    print(collections.summary())
    for arm, figures in arms.items():
        latency = figures["reply_latency_us"]
        print(
            f"{arm}: sim's reply latency p50 {latency['p50']:.1f} us, p99 {latency['p99']:.1f} us,"
            f" p99.9 {latency['p999']:.1f} us; {figures['missed_replies']}"
            f" ({figures['missed_before_first_reply']} before the first reply,"
            f" {figures['missed_after_short_gap']} after a short gap) of"
            f" {figures['cycles']} cycles missed"
        )


if __name__ == "__main__":
    main()
