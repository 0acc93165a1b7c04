"""Test and benchmark tooling: a minimal EGM sensor (the service's side) and a sim launcher.

`EgmProbe` binds a UDP port, receives the robot's feedback and replies to its source address,
like abb-robot-client does. `spawn_sim` starts `python -m sim_robot` as a separate process and
waits for its `READY` line. Not used by the sim itself.
"""

from __future__ import annotations

import os
import select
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
