"""The floor under the lockstep speed: a UDP round trip between two Python processes.

    .venv/bin/python bench/bench_udp_roundtrip.py [--n 10000]

Hot (each side goes straight back to recv) and paced like lockstep (the client leaves its peer
idle for 250 µs between round trips, so each send has to wake it).
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time

from common import machine

DATAGRAM = b"x" * 362  # an EgmRobot's size


def _echo() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        print(sock.getsockname()[1], flush=True)
        while True:
            data, addr = sock.recvfrom(2048)
            if data == b"quit":
                return
            sock.sendto(data[:67], addr)  # an EgmSensor's size


def _round_trips(sock: socket.socket, port: int, n: int, idle_s: float) -> float:
    total = 0.0
    for _ in range(n):
        if idle_s:
            until = time.perf_counter() + idle_s
            while time.perf_counter() < until:
                pass
        started = time.perf_counter()
        sock.sendto(DATAGRAM, ("127.0.0.1", port))
        sock.recvfrom(2048)
        total += time.perf_counter() - started
    return total / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=10000)
    parser.add_argument("echo", nargs="?")
    args = parser.parse_args()
    if args.echo == "echo":
        _echo()
        return
    peer = subprocess.Popen([sys.executable, __file__, "echo"], stdout=subprocess.PIPE, text=True)
    assert peer.stdout is not None
    port = int(peer.stdout.readline())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        _round_trips(sock, port, 500, 0.0)
        hot = _round_trips(sock, port, args.n, 0.0)
        paced = _round_trips(sock, port, args.n // 4, 250e-6)
        sock.sendto(b"quit", ("127.0.0.1", port))
    peer.wait()
    print(f"machine: {machine()}")
    print(
        f"UDP round trip, hot: {hot * 1e6:.1f} µs; peer idle 250 µs before each: "
        f"{paced * 1e6:.1f} µs"
    )
    print(
        f"a 4 ms lockstep cycle with no computation could run at most {0.004 / paced:.0f}× "
        "real time"
    )


if __name__ == "__main__":
    main()
