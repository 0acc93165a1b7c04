"""Memory soak: the daemon running the long exp1 at 250 Hz against the real-time sim; the
daemon's resident memory sampled every few seconds, and its slope.

    .venv/bin/python bench/bench_soak_memory.py [--duration 600] [--interval 5] [--rate 250]
        [--config configs/exp1_rigid_circle_long.toml] [--tracemalloc] [--out DIR]

Prints the daemon's RSS over time and the least-squares slope in MB/min after a warm-up (the
first 20 % of the samples), and the same for the recording's writer process. With
``--tracemalloc`` the daemon traces its allocations from the end of the warm-up on (4 frames;
slower, but the loop keeps up) and every 30 s writes the allocation sites that grew most into
``tracemalloc.txt``; the last of those is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO, machine

from tests.integration.processes import running_cell

# Imported by the daemon's interpreter at start-up (via PYTHONPATH) when --tracemalloc is on.
SITECUSTOMIZE = """
import os, threading, time, tracemalloc
_out = os.environ.get("FORCEPLAN_TRACEMALLOC_OUT")
with open("/proc/self/cmdline", "rb") as _f:
    _daemon = b"forceplan.service.cli" in _f.read()  # not the sim, not the writer


def _dump():
    # traced from the warm-up on only: start-up is not growth, and tracing costs time
    time.sleep(float(os.environ.get("FORCEPLAN_TRACEMALLOC_WARMUP", "30")))
    tracemalloc.start(int(os.environ.get("FORCEPLAN_TRACEMALLOC_FRAMES", "4")))
    skip = [tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, __file__)]
    time.sleep(5)
    base = tracemalloc.take_snapshot().filter_traces(skip)
    while True:
        time.sleep(30)
        snap = tracemalloc.take_snapshot().filter_traces(skip)
        stats = snap.compare_to(base, "traceback")
        total = sum(s.size_diff for s in stats)
        lines = [f"traced growth since the warm-up: {total / 1e3:+.1f} kB; top sites"]
        for stat in stats[:10]:
            lines.append(f"{stat.size_diff / 1e3:+10.1f} kB {stat.count_diff:+7d} blocks")
            lines += [f"        {line}" for line in stat.traceback.format()]
        with open(_out, "w") as f:
            f.write("\\n".join(lines) + "\\n")


if _out and _daemon:
    threading.Thread(target=_dump, daemon=True).start()
"""


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def slope_mb_per_min(t: list[float], mb: list[float]) -> float:
    """Least-squares slope after the warm-up (the first 20 % of the samples)."""
    skip = len(t) // 5
    ts, ms = np.asarray(t[skip:]), np.asarray(mb[skip:])
    if len(ts) < 3:
        return float("nan")
    return float(np.polyfit(ts / 60.0, ms, 1)[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="s of real time")
    parser.add_argument("--interval", type=float, default=5.0, help="s between RSS samples")
    parser.add_argument("--rate", type=float, default=250.0)
    parser.add_argument(
        "--config", type=Path, default=REPO / "configs" / "exp1_rigid_circle_long.toml"
    )
    parser.add_argument("--tracemalloc", action="store_true")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="forceplan-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    if args.tracemalloc:
        (out / "site").mkdir(exist_ok=True)
        (out / "site" / "sitecustomize.py").write_text(SITECUSTOMIZE)
        os.environ["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(out / "site"), os.environ.get("PYTHONPATH")) if p
        )
        os.environ["FORCEPLAN_TRACEMALLOC_OUT"] = str(out / "tracemalloc.txt")
        os.environ["FORCEPLAN_TRACEMALLOC_WARMUP"] = str(min(60.0, args.duration / 5))
    print(f"machine: {machine()}")
    print(f"{args.config.name} at {args.rate:g} Hz, real time, {args.duration:g} s")
    sim_args = ["--duration", str(args.duration), "--stats", str(out / "sim_stats.json")]
    samples: dict[str, tuple[list[float], list[float]]] = {"daemon": ([], []), "writer": ([], [])}
    with running_cell(
        args.config, out, lockstep=False, rate=args.rate, exit_when_done=False, sim_args=sim_args
    ) as cell:
        t0 = time.monotonic()
        while cell.sim.poll() is None and time.monotonic() - t0 < args.duration + 60:
            now = time.monotonic() - t0
            for name, pids in (
                ("daemon", [cell.daemon.pid]),
                ("writer", children(cell.daemon.pid)),
            ):
                values = [v for v in (rss_mb(p) for p in pids) if v is not None]
                if values:
                    samples[name][0].append(now)
                    samples[name][1].append(sum(values))
            time.sleep(args.interval)
    _report(samples, out)


def _report(samples: dict[str, tuple[list[float], list[float]]], out: Path) -> None:
    for name, (t, mb) in samples.items():
        if not mb:
            print(f"{name}: no samples")
            continue
        print(
            f"{name} RSS: {mb[0]:.1f} MB at {t[0]:.0f} s -> {mb[-1]:.1f} MB at {t[-1]:.0f} s,"
            f" max {max(mb):.1f} MB; slope after warm-up {slope_mb_per_min(t, mb):+.3f} MB/min"
        )
    daemon_t, daemon_mb = samples["daemon"]
    print(
        "daemon RSS samples (s: MB): "
        + ", ".join(
            f"{t:.0f}: {m:.1f}"
            for t, m in list(zip(daemon_t, daemon_mb, strict=True))[:: max(1, len(daemon_t) // 12)]
        )
    )
    stats = out / "sim_stats.json"
    if stats.exists():
        arm = json.loads(stats.read_text())["arms"]["rob1"]
        print(
            f"sim: {arm['cycles']} cycles, missed replies {arm['missed_replies']},"
            f" reply latency {arm['reply_latency_us']}"
        )
    size = sum(p.stat().st_size for p in out.glob("run*.mcap"))
    print(f"recording: {size / 1e6:.1f} MB in {out}")
    trace = out / "tracemalloc.txt"
    if trace.exists():
        print(trace.read_text())


if __name__ == "__main__":
    main()
