"""Fuzz the daemon's and the sim's EGM ports with hostile datagrams; count every one.

    .venv/bin/python bench/bench_fuzz.py [--count 1000000] [--seed 1] [--strangers 8]

exp1 with `autostart = false`: the daemon holds the robot where it is, so any motion is the
fuzz's doing. Phase 1: the daemon alone (no robot yet), 40 % of the datagrams at its port, all
decoded and refused. Phase 2: the sim (real time) in session, 30 % at the daemon and 30 % at
the sim, from the same stranger sockets. The kinds are in `bench/fuzz_datagrams.py`. Sending
waits while a receive queue holds more than `--queue` bytes, so the run goes at the pace of the
receivers (and the kernel drops little); what it drops it counts, and so does this report.

Figures: crashes (both processes alive, exit 0, no traceback), motion (sessions opened, the
daemon's states, the joints' and the targets' spread, datagrams sent back to strangers), and
the balance of every datagram: the daemon's drop counters in its exit line, the sim's in its,
and the kernel's drops read from /proc/net/udp.
"""

from __future__ import annotations

import argparse
import ast
import re
import signal
import socket
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from common import REPO, machine
from fuzz_datagrams import hostile_pool

from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.processes import free_udp_port
from forceplan.service.runtime.daemon import ADMIT_AFTER
from tests.integration.strangers import (
    daemon_process,
    exit_drops,
    sim_port,
    sim_process,
    with_robot_address,
)

EXP1 = REPO / "configs" / "exp1_rigid_circle.toml"
# Not datagrams from anybody: robot datagrams missing, feedback not stepped, queue overflow.
NOT_DATAGRAMS = {"sequence_gap", "not_stepped", "events_overflowed", "kernel"}
ROBOT_ONLY = {"duplicate", "reordered", "stale"}  # sequencing of the robot's own feedback


@dataclass
class Sent:
    daemon: int = 0
    sim: int = 0
    seconds: float = 0.0


def udp_queue(port: int) -> tuple[int, int] | None:
    """(bytes waiting in the receive queue, datagrams the kernel dropped) of the loopback UDP
    socket bound to `port`, from /proc/net/udp (Linux); None if there is none."""
    local = f"0100007F:{port:04X}"
    with open("/proc/net/udp") as table:
        for row in table:
            fields = row.split()
            if len(fields) >= 13 and fields[1] == local:
                return int(fields[4].split(":")[1], 16), int(fields[12])
    return None


def _drain_wait(ports: list[int], limit: int, timeout: float = 30.0) -> None:
    """Sleep while any of `ports` holds more than `limit` bytes unread."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        queues = [udp_queue(port) for port in ports]
        if all(q is None or q[0] <= limit for q in queues):
            return
        time.sleep(0.002)


def fuzz(
    pools: dict[int, list[bytes]], count: dict[int, int], socks: list[socket.socket], queue: int
) -> dict[int, int]:
    """Send `count[port]` datagrams from `pools[port]` to each port, round robin over the
    stranger sockets, in bursts paced by the receivers' queues. Returns what was sent."""
    sent = dict.fromkeys(count, 0)
    burst = 64
    ports = list(count)
    k = 0
    while any(sent[p] < count[p] for p in ports):
        for port in ports:
            pool = pools[port]
            for _ in range(min(burst, count[port] - sent[port])):
                data = pool[(sent[port] * 7919) % len(pool)]
                socks[k % len(socks)].sendto(data, ("127.0.0.1", port))
                sent[port] += 1
                k += 1
        _drain_wait(ports, queue)
    _drain_wait(ports, 0)
    return sent


def _replies(socks: list[socket.socket]) -> int:
    got = 0
    for sock in socks:
        sock.setblocking(False)
        while True:
            try:
                sock.recv(65536)
            except BlockingIOError:
                break
            got += 1
    return got


def _config(folder: Path) -> Path:
    config = with_robot_address(EXP1, "127.0.0.1", folder)
    text = config.read_text().replace(
        'name = "exp1 circle on the inclined plane"', 'name = "hold"\nautostart = false'
    )
    config.write_text(text)
    return config


def _sim_drops(log_text: str) -> dict[str, int]:
    found = re.search(r"drops (\{.*?\}), rejected", log_text)
    assert found, "the sim logged no exit line"
    drops: dict[str, int] = ast.literal_eval(found.group(1))
    return drops


def _wait_for(path: Path, text: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        if time.monotonic() > deadline:
            raise RuntimeError(f"{path.name} never said {text!r}")
        time.sleep(0.05)


@dataclass
class Outcome:
    phase1: Sent
    phase2: Sent
    daemon_rc: int
    sim_rc: int
    alive: tuple[bool, bool]
    replies: int
    sim_kernel: int
    daemon_log: str
    sim_log: str
    sessions: list[str]
    transitions: list[str]
    joints_spread: float
    targets_spread: float
    sim_port: int


def run_cell(args: argparse.Namespace, pools: dict[str, list[bytes]], out: Path) -> Outcome:
    """Phase 1 at the daemon alone, phase 2 at both with the sim in session; then stop both."""
    n1, n2 = round(args.count * 0.4), round(args.count * 0.3)
    n3 = args.count - n1 - n2
    config, port = _config(out), free_udp_port()
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(args.strangers)]
    for sock in socks:
        sock.bind(("127.0.0.1", 0))
    with daemon_process(config, out, port) as daemon:
        t0 = time.monotonic()
        sent = fuzz({port: pools["robot"]}, {port: n1}, socks, args.queue)
        phase1 = Sent(daemon=sent[port], seconds=time.monotonic() - t0)
        with sim_process(config, out, port) as sim:
            _wait_for(out / "daemon.log", "robot session first")
            sport = sim_port((out / "sim.log").read_text())
            t0 = time.monotonic()
            sent = fuzz(
                {port: pools["robot"], sport: pools["sensor"]},
                {port: n2, sport: n3},
                socks,
                args.queue,
            )
            phase2 = Sent(daemon=sent[port], sim=sent[sport], seconds=time.monotonic() - t0)
            time.sleep(0.5)
            alive = (daemon.poll() is None, sim.poll() is None)
            queue = udp_queue(sport)
            replies = _replies(socks)
            daemon.send_signal(signal.SIGTERM)
            daemon_rc = daemon.wait(timeout=60)
            sim.send_signal(signal.SIGTERM)
            sim_rc = sim.wait(timeout=60)
    recording = read_recording(out / "run.mcap")
    table = recording.cycles["rob1"]
    return Outcome(
        phase1=phase1,
        phase2=phase2,
        daemon_rc=daemon_rc,
        sim_rc=sim_rc,
        alive=alive,
        replies=replies,
        sim_kernel=0 if queue is None else queue[1],
        daemon_log=(out / "daemon.log").read_text(),
        sim_log=(out / "sim.log").read_text(),
        sessions=[e.detail for e in recording.events if e.kind == "link:session_started"],
        transitions=[e.kind for e in recording.events if "->" in e.kind],
        joints_spread=float(np.ptp(table.q, axis=0).max()),
        targets_spread=float(np.ptp(table.q_d, axis=0).max()),
        sim_port=sport,
    )


def report(args: argparse.Namespace, kinds: dict[str, Counter[str]], o: Outcome) -> bool:
    """Print the figures; True when every claim holds."""
    drops = exit_drops(o.daemon_log)
    sim_drops = _sim_drops(o.sim_log)
    strangers = {k: v for k, v in drops.items() if k not in NOT_DATAGRAMS | ROBOT_ONLY}
    counted = sum(strangers.values()) - (ADMIT_AFTER - 1)  # the sim's own admission
    kernel, gaps = drops.get("kernel", 0), drops.get("sequence_gap", 0)
    to_daemon = o.phase1.daemon + o.phase2.daemon
    daemon_balance = counted + kernel - gaps - to_daemon
    sim_counted = sim_drops.get("foreign_peer", 0)
    sim_balance = sim_counted + o.sim_kernel - o.phase2.sim
    crashes = [
        not o.alive[0], not o.alive[1], o.daemon_rc != 0, o.sim_rc != 0,
        "Traceback" in o.daemon_log + o.sim_log, drops.get("internal_error", 0) > 0,
    ]  # fmt: skip
    motion = [
        len(o.sessions) != 1 or str(o.sim_port) not in o.sessions[0], bool(o.transitions),
        o.joints_spread > 1e-4, o.targets_spread > 0.0, o.replies > 0,
    ]  # fmt: skip
    print(f"machine: {machine()} (shared, under contention)")
    print(f"fuzz: {args.count} hostile datagrams, seed {args.seed}, {args.strangers} strangers")
    for side, counts in kinds.items():
        print(f"  kinds at the {side}: {dict(counts)}")
    print(
        f"  phase 1, no robot: {o.phase1.daemon} at the daemon in {o.phase1.seconds:.1f} s "
        f"({o.phase1.daemon / o.phase1.seconds:.0f}/s)"
    )
    rate = (o.phase2.daemon + o.phase2.sim) / o.phase2.seconds
    print(
        f"  phase 2, robot in session: {o.phase2.daemon} at the daemon, {o.phase2.sim} at the "
        f"sim in {o.phase2.seconds:.1f} s ({rate:.0f}/s)"
    )
    print(f"crashes: {sum(crashes)} (alive {o.alive}, exit codes {o.daemon_rc}/{o.sim_rc})")
    print(
        f"motion: sessions {o.sessions}, transitions {o.transitions or 'none'}, joints spread "
        f"{o.joints_spread:.2e} rad, targets spread {o.targets_spread:.2e} rad, "
        f"datagrams to strangers {o.replies}"
    )
    print(f"daemon: dropped {drops}")
    print(
        f"  strangers' datagrams counted {counted} + kernel drops {kernel} - robot datagrams "
        f"the kernel dropped (gaps) {gaps} = {counted + kernel - gaps} of {to_daemon} sent "
        f"(balance {daemon_balance:+d})"
    )
    print(f"sim: drops {sim_drops}")
    print(
        f"  foreign_peer {sim_counted} + kernel drops {o.sim_kernel} = "
        f"{sim_counted + o.sim_kernel} of {o.phase2.sim} sent (balance {sim_balance:+d})"
    )
    return not any(crashes) and not any(motion) and daemon_balance == 0 and sim_balance == 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--count", type=float, default=1e6, help="datagrams in all")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--strangers", type=int, default=8, help="stranger sockets")
    parser.add_argument("--pool", type=int, default=50_000, help="distinct datagrams per side")
    parser.add_argument("--queue", type=int, default=64 * 1024, help="receive-queue bytes")
    args = parser.parse_args()
    args.count = int(args.count)
    rng = np.random.default_rng(args.seed)
    size = max(1, min(args.count, args.pool))
    pools, kinds = {}, {}
    for side, aim in (("robot", "daemon"), ("sensor", "sim")):
        pools[side], made = hostile_pool(rng, size, side)
        kinds[aim] = Counter(made)
    with TemporaryDirectory(prefix="forceplan-fuzz-") as tmp:
        outcome = run_cell(args, pools, Path(tmp))
    return 0 if report(args, kinds, outcome) else 1


if __name__ == "__main__":
    sys.exit(main())
