"""Real-time loop at 250 Hz: step latency (feedback received → command sent) and missed cycles.

Runs experiment 1 with the sim in real time (wall clock, 4 ms cycle) and the daemon's outer
loop at 250 Hz, for the whole task (≥ 60 s), then reads the recording.

    .venv/bin/python bench/bench_loop_latency.py [--rate 250] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from common import REPO, machine

from forceplan.service.analysis.telemetry import read_recording
from tests.integration.processes import running_cell


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rate", type=float, default=250.0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="forceplan-latency-"))
    config = REPO / "configs" / "exp1_rigid_circle.toml"
    with running_cell(config, out, lockstep=False, rate=args.rate) as cell:
        cell.daemon.wait(timeout=600)
    table = read_recording(out / "run.mcap").cycles["rob1"]
    latency_ms = table.latency_s * 1e3
    steps = np.round(np.diff(table.t) / 0.004).astype(int)
    missed = int(np.sum(steps[steps > 1] - 1))
    duration = float(table.t[-1] - table.t[0])
    p50, p99, p999 = np.percentile(latency_ms, [50, 99, 99.9])
    print(f"machine: {machine()}")
    print(
        f"real-time loop, outer rate {args.rate:g} Hz, {duration:.1f} s of robot time, "
        f"{len(table.t)} steps"
    )
    print(
        f"step latency ms: p50 {p50:.3f}  p99 {p99:.3f}  p99.9 {p999:.3f}  "
        f"max {latency_ms.max():.3f}"
    )
    print(f"missed robot cycles (feedback not stepped): {missed} of {len(table.t) + missed}")
    print(f"sim: {(out / 'sim.log').read_text().strip().splitlines()[-1]}")
    print(f"recording: {out / 'run.mcap'}")


if __name__ == "__main__":
    main()
