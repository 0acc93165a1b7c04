"""Test and benchmark tooling: a minimal EGM sensor (the service's side) and a sim launcher.

`EgmProbe` binds a UDP port, receives the robot's feedback and replies to its source address,
like abb-robot-client does. `spawn_sim` starts `python -m sim_robot` as a separate process and
waits for its `READY` line. `CellProbe` plays the sensor side of every arm of a cell in
lockstep. Not used by the sim itself.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
from numpy.typing import NDArray

from forceplan.adapters.egm import (
    EgmDecodeError,
    RobotFeedback,
    SensorCommand,
    decode_robot,
    encode_sensor,
)

F64 = NDArray[np.float64]
ROOT = Path(__file__).resolve().parent.parent


class EgmProbe:
    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.port: int = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None
        self.seqno = 0
        self.bad = 0

    def recv(self, timeout: float = 2.0) -> RobotFeedback | None:
        """The next feedback datagram (not the newest: tests want every cycle), or None."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self.sock], [], [], left)
            if not ready:
                return None
            data, addr = self.sock.recvfrom(65536)
            try:
                fb = decode_robot(data)
            except EgmDecodeError:
                self.bad += 1
                continue
            self.peer = addr
            return fb

    def send(self, **fields: F64 | None) -> None:
        assert self.peer is not None, "no robot yet"
        self.raw(encode_sensor(SensorCommand(seqno=self.seqno, **fields)))  # type: ignore[arg-type]
        self.seqno += 1

    def raw(self, data: bytes) -> None:
        assert self.peer is not None
        self.sock.sendto(data, self.peer)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def probe_pair() -> list[EgmProbe]:
    """Two probes on consecutive ports (PORT, PORT + 1): the sensor side of a two-arm cell, as
    `spawn_sim(config, probes[0].port)` points arm i at PORT + i."""
    for _ in range(50):
        first = EgmProbe()
        try:
            return [first, EgmProbe(port=first.port + 1)]
        except OSError:
            first.close()
    raise RuntimeError("no two consecutive free UDP ports")


def spawn_sim(
    config: str | Path, port: int, *args: str, ready_timeout: float = 60.0
) -> subprocess.Popen[str]:
    """Start the sim pointed at 127.0.0.1:`port`; returns once it printed READY."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "forceplan.sim_robot",
            str(config),
            "--sensor",
            f"127.0.0.1:{port}",
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    assert proc.stdout is not None
    deadline = time.monotonic() + ready_timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.strip() == "READY":
            return proc
    proc.kill()
    out, err = proc.communicate()
    raise RuntimeError(f"sim did not get ready: rc={proc.returncode} {out} {err}")


class CellProbe:
    """A sim serving a cell of n arms, started on consecutive ports, driven one cycle at a time:
    `step` sends one command per arm and returns every arm's next feedback. With `truth`, the
    sim's ground truth (sim_robot/truth_log.py) is read back by `finish`."""

    def __init__(self, config: str | Path, n_arms: int, *args: str, truth: Path | None = None):
        self.probes = probe_pair() if n_arms == 2 else [EgmProbe()]
        self.truth = truth
        extra = ("--truth", str(truth)) if truth is not None else ()
        try:
            self.proc = spawn_sim(config, self.probes[0].port, *args, *extra)
        except Exception:
            self.close()
            raise
        self.fbs = [self._recv(p) for p in self.probes]

    @staticmethod
    def _recv(probe: EgmProbe) -> RobotFeedback:
        fb = probe.recv(timeout=10.0)
        assert fb is not None, "the sim stopped sending"
        return fb

    @property
    def t(self) -> float:
        """The robot's clock [s] (the first arm's `tm`)."""
        return (self.fbs[0].time_ms or 0) / 1000.0

    def step(self, commands: list[dict[str, F64]]) -> list[RobotFeedback]:
        for probe, fields in zip(self.probes, commands, strict=True):
            probe.send(**fields)
        self.fbs = [self._recv(p) for p in self.probes]
        return self.fbs

    def finish(self) -> tuple[dict[str, object], dict[str, F64]]:
        """SIGTERM, wait, and the ground truth's summary and arrays (empty without `truth`)."""
        self.proc.send_signal(signal.SIGTERM)
        _, err = self.proc.communicate(timeout=60)
        assert self.proc.returncode == 0, err
        self.close()
        if self.truth is None:
            return {}, {}
        summary = json.loads((self.truth / "sim_truth.json").read_text())
        with np.load(self.truth / "sim_truth.npz") as data:
            arrays = {k: data[k] for k in data.files}
        return summary, arrays

    def close(self) -> None:
        proc = getattr(self, "proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.communicate()
        for probe in self.probes:
            probe.close()
