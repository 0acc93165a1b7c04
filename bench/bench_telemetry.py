"""Benchmark: cost of Recorder.write_cycle in the loop and file size per minute at 250 Hz.

Run: ``.venv/bin/python bench/bench_telemetry.py [--seconds 20] [--compression zstd|lz4|none]``

The records are written at 250 Hz of wall time (as the loop writes them), so the writer
process keeps up as it would in the daemon; then the same records once more in a burst with
``inline=True`` (the whole cost of a record, framing and compression included, in-process).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType

from forceplan.service.analysis.telemetry import CycleRecord, Recorder

RATE_HZ = 250.0


def records(n: int) -> list[CycleRecord]:
    """Realistic-looking cycles (full-precision floats, like a live loop produces)."""
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        t = k / RATE_HZ
        th = 2 * math.pi * t / 60.0
        x0 = [0.9 + 0.04 * math.sin(th), 0.029 * math.cos(th), 0.5 + 0.0275 * math.cos(th)]
        x = (np.array(x0) + rng.normal(scale=5e-4, size=3)).tolist()
        f = (np.array([0.0, 0.0, 9.5]) + rng.normal(scale=0.3, size=3)).tolist()
        out.append(
            CycleRecord(
                t=t,
                arm="rob1",
                state="track",
                q=rng.normal(size=6).tolist(),
                q_d=rng.normal(size=6).tolist(),
                x=x,
                x_0=x0,
                x_d=(np.array(x0) + rng.normal(scale=1e-4, size=3)).tolist(),
                f=f,
                f_d=[0.0, 0.0, 10.0],
                e_f=[-f[0], -f[1], 10.0 - f[2]],
                x_f=rng.normal(scale=1e-4, size=3).tolist(),
                outer=k % 10 == 0,
                latency_s=float(rng.uniform(1e-4, 5e-4)),
                extra={"ik_iters": 3.0, "seq_gap": 0.0},
            )
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0, help="run length (wall = robot)")
    ap.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    args = ap.parse_args()
    comp = {
        "zstd": CompressionType.ZSTD,
        "lz4": CompressionType.LZ4,
        "none": CompressionType.NONE,
    }[args.compression]
    n = int(args.seconds * RATE_HZ)
    recs = records(n)
    times = np.empty(n)
    meta = {"experiment": "bench", "outer_rate_hz": 25.0}
    clock = time.perf_counter
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        rec = Recorder(path, meta=meta, compression=comp)
        t_start = time.monotonic()
        for i, r in enumerate(recs):
            t0 = clock()
            rec.write_cycle(r)
            times[i] = clock() - t0
            time.sleep(max(0.0, t_start + (i + 1) / RATE_HZ - time.monotonic()))
        t_close = clock()
        rec.close()
        close_s = clock() - t_close
        size = path.stat().st_size
        inline = Path(tmp) / "inline.mcap"
        t_inline = clock()
        with Recorder(inline, meta=meta, compression=comp, inline=True) as rec_inline:
            for r in recs:
                rec_inline.write_cycle(r)
        inline_us = (clock() - t_inline) / n * 1e6
    us = times * 1e6
    print(f"{n} cycles ({args.seconds:.0f} s at {RATE_HZ:.0f} Hz), compression={args.compression}")
    print(
        f"write_cycle (the loop's cost): mean {us.mean():.1f} us, median {np.median(us):.1f} us,"
        f" p99 {np.percentile(us, 99):.1f} us, max {us.max():.0f} us; drops {rec.drops or 0}"
    )
    print(f"close() (the writer finishes): {close_s * 1e3:.1f} ms")
    print(f"the whole cost of a record in-process (inline): {inline_us:.1f} us")
    per_min = size / (args.seconds / 60.0)
    print(f"file: {size / 1e6:.2f} MB -> {per_min / 1e6:.2f} MB per minute at {RATE_HZ:.0f} Hz")


if __name__ == "__main__":
    main()
