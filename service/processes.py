"""Child-process helpers shared by the demo, the benchmarks and the integration tests."""

from __future__ import annotations

import signal
import socket
import subprocess
import threading
import time
from typing import IO

READY_TIMEOUT_S = 60.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_ready(
    process: subprocess.Popen[str], name: str, sink: IO[str], timeout: float = READY_TIMEOUT_S
) -> None:
    """Read the child's stdout into `sink` until it prints READY; raise if it never does."""
    assert process.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if line.strip() == "READY":
            return
        if line:
            sink.write(line)
            sink.flush()
        elif process.poll() is not None:
            break
    raise RuntimeError(f"{name} did not become ready (exit code {process.poll()})")


def drain_into(stream: IO[str] | None, sink: IO[str]) -> threading.Thread | None:
    """Copy a child's stdout into `sink` from a thread, so its pipe never fills."""
    if stream is None:
        return None

    def pump() -> None:
        for line in stream:
            sink.write(line)
            sink.flush()

    thread = threading.Thread(target=pump, daemon=True)
    thread.start()
    return thread


def stop_process(process: subprocess.Popen[str] | None, timeout: float = 15.0) -> None:
    """SIGTERM, then SIGKILL after `timeout` s. Idempotent."""
    if process is None or process.poll() is not None:
        return
    process.send_signal(signal.SIGTERM)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
