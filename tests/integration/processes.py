"""Start the daemon and the sim as real processes on loopback, as the demo does."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.processes import drain_into, free_udp_port, stop_process, wait_ready

REPO = Path(__file__).resolve().parents[2]
CONFIGS = REPO / "configs"


@dataclass
class Cell:
    daemon: subprocess.Popen[str]
    sim: subprocess.Popen[str]
    out_dir: Path

    def progress(self, timeout: float = 120.0) -> Iterator[dict[str, Any]]:
        """The daemon's progress per arm, until it exits or `timeout` s pass."""
        assert self.daemon.stdout is not None
        deadline = time.monotonic() + timeout
        for line in self.daemon.stdout:
            if time.monotonic() > deadline:
                return
            try:
                message = json.loads(line)
            except json.JSONDecodeError:
                continue
            yield message["progress"]


@contextmanager
def running_cell(
    config: Path,
    out_dir: Path,
    *,
    lockstep: bool = True,
    rate: float | None = None,
    exit_when_done: bool = True,
    seed: int = 1,
    daemon_args: Sequence[str] = (),
    sim_args: Sequence[str] = (),
) -> Iterator[Cell]:
    port = free_udp_port()
    daemon_cmd = [sys.executable, "-m", "service.cli", "run", str(config), "--out", str(out_dir)]
    daemon_cmd += ["--port", str(port), "--progress-json"]
    if exit_when_done:
        daemon_cmd.append("--exit-when-done")
    if rate is not None:
        daemon_cmd += ["--rate", str(rate)]
    daemon_cmd += list(daemon_args)
    sim_cmd = [sys.executable, "-m", "sim_robot", str(config), "--seed", str(seed)]
    sim_cmd += ["--sensor", f"127.0.0.1:{port}"]
    if lockstep:
        sim_cmd.append("--lockstep")
    sim_cmd += list(sim_args)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "daemon.log", "w") as dlog, open(out_dir / "sim.log", "w") as slog:
        daemon = subprocess.Popen(daemon_cmd, stdout=subprocess.PIPE, stderr=dlog, text=True)
        sim: subprocess.Popen[str] | None = None
        try:
            wait_ready(daemon, "the daemon", dlog)
            sim = subprocess.Popen(sim_cmd, stdout=subprocess.PIPE, stderr=slog, text=True)
            wait_ready(sim, "the sim", slog)
            drain_into(sim.stdout, slog)
            yield Cell(daemon, sim, out_dir)
        finally:
            stop_process(sim)
            stop_process(daemon)
