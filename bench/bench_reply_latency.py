"""Robot-side reply latency: the same real-time sim answered by a bare echo client, then by the
daemon running exp1, in one run; both, and their ratio.

    .venv/bin/python bench/bench_reply_latency.py [--duration 600] [--rate 250]
        [--config configs/exp1_rigid_circle_long.toml] [--lockstep] [--out DIR]
        [--pin] [--busy-poll] [--replay] [--echo-polls] [--rounds N]

The sim (`forceplan sim ... --stats FILE`, its own process) measures, per cycle, the time from
sending its feedback to the arrival of the first reply (kernel receive timestamps), and the
cycles with no reply before the next send: what any sensor-side program costs the robot. Of
those, "after a short gap" are the ones whose next feedback the sim sent within half a cycle
of this one's send returning (the sim was late, sending or stepping, and caught up): the echo
answers both of two such feedbacks, the daemon only
the newer (EGM's rule), so these misses are the sim's lateness more than the sensor's.
Run 1: a minimal EGM sensor loop in this process (blocking receive, raw protobuf, echoes the
feedback joints). Run 2: `forceplan run CONFIG --rate R` (recording on). `--duration` is
simulated seconds, which in real time are wall seconds; the default is the 10-minute soak of
the long exp1 variant (ten circles). With `--lockstep` both runs are lockstep and their speeds
are printed too.

`--pin` puts the sim on CPU 0 and the sensor side (the echo loop, the daemon's loop thread by
FORCEPLAN_RT_CPUS=1) on CPU 1: the sim on the other core, as a robot controller is another
computer. `--busy-poll` runs the daemon with FORCEPLAN_RT_BUSY_POLL=1 (its loop never sleeps;
the echo client stays a plain blocking receive). `--echo-polls` makes the echo and replay
clients poll a non-blocking socket instead: the floor of a client that never sleeps, as the
daemon does not between a lockstep sim's cycles while the machine has a core to spare.

`--rounds N` runs echo then daemon N times, alternating, and prints each round's ratios and
their median: a VM whose speed drifts over minutes moves both clients of a round alike.

`--replay` adds run 3: the echo loop, but answering each feedback with the joints the daemon
sent for that robot time in run 2 (from its recording). The echo leaves the arm at rest in free
space, the replay drives it along the daemon's path into contact: the same sim doing the same
physics, with a sensor side that costs what the echo costs. In lockstep, daemon against replay
is what the daemon costs over the wire; replay against echo is what contact costs the sim.

Each run also gets the machine's part: the steal time per CPU (/proc/stat), and how often the
kernel's softirq threads ran and how long they waited for their CPU (their schedstat): work the
kernel deferred there, a reply's delivery among it, waits behind whatever holds that CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from common import REPO, machine

from forceplan.adapters.egm import egm_pb2 as pb
from forceplan.adapters.egm.axes import to_abb_axes
from forceplan.service.analysis.telemetry import CycleTable, read_recording
from forceplan.service.config import load_experiment
from forceplan.service.processes import drain_into
from forceplan.service.runtime.daemon import ARRIVED_KEY, KERNEL_ARRIVED_KEY
from tests.harness import EgmProbe, spawn_sim
from tests.integration.processes import running_cell

ROWS = (("p50", "p50"), ("p99", "p99"), ("p99.9", "p999"), ("max", "max"), ("mean", "mean"))


def _echo(
    sock: socket.socket, idle_s: float, targets: dict[int, list[float]], polls: bool = False
) -> int:
    """Answer every feedback until the robot is silent for `idle_s`: with the joints (ABB axes,
    degrees) in `targets` for its robot time tm (ms) where there are any (the replay: the sim
    then does the daemon run's physics, contact included, for what an echo costs), else with
    the feedback's own joints (the echo: `targets` empty). `polls`: a non-blocking receive in a
    loop instead of sleeping in it (as the daemon does between a lockstep sim's cycles)."""
    sock.settimeout(0.0 if polls else idle_s)
    msg, out = pb.EgmRobot(), pb.EgmSensor()
    out.header.mtype = pb.EgmHeader.MSGTYPE_CORRECTION
    n = 0
    heard = time.perf_counter()
    while True:
        try:
            data, addr = sock.recvfrom(65536)
        except BlockingIOError:
            if time.perf_counter() - heard > idle_s:
                return n
            continue
        except TimeoutError:
            return n
        heard = time.perf_counter()
        msg.ParseFromString(data)
        out.header.seqno = n
        del out.planned.joints.joints[:]
        target = targets.get(msg.header.tm)
        out.planned.joints.joints.extend(target or msg.feedBack.joints.joints)
        sock.sendto(out.SerializeToString(), addr)
        n += 1


def replay_targets(recording: Path, coupled: bool) -> dict[int, list[float]]:
    """The daemon's joint targets by the robot time (ms) of the feedback each answered."""
    table = read_recording(recording).cycles["rob1"]
    out = {}
    for t, q_d in zip(table.t, table.q_d, strict=True):
        out[round(t * 1000.0)] = np.degrees(to_abb_axes(q_d, j23_coupled=coupled)).tolist()
    return out


SIM_CPU, SENSOR_CPU = 0, 1  # with --pin


def _pin_to(cpu: int | None) -> None:
    """This process (and the children it starts from now on) on `cpu`; None: leave it."""
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def run_echo(
    config: Path,
    duration: float,
    stats: Path,
    lockstep: bool,
    pin: bool,
    targets: dict[int, list[float]] | None = None,
    polls: bool = False,
) -> str:
    """The sim answered by the echo client (or, given `targets`, the replay client); returns
    the sim's summary line."""
    mode = ["--lockstep"] if lockstep else []
    everywhere = os.sched_getaffinity(0)
    with EgmProbe() as probe:
        _pin_to(SIM_CPU if pin else None)
        proc = spawn_sim(
            config, probe.port, "--duration", str(duration), "--stats", str(stats), *mode
        )
        _pin_to(SENSOR_CPU if pin else None)
        _echo(probe.sock, 3.0, targets or {}, polls)
        os.sched_setaffinity(0, everywhere)
        text, _ = proc.communicate(timeout=60)
    return text.strip().splitlines()[-1]


def run_daemon(
    config: Path, duration: float, stats: Path, rate: float, out: Path, lockstep: bool,
    realtime: dict[str, str],
) -> str:  # fmt: skip
    """The sim answered by the daemon (exp1 at `rate`); returns the sim's summary line."""
    sim_args = ["--duration", str(duration), "--stats", str(stats)]
    everywhere = os.sched_getaffinity(0)
    _pin_to(SIM_CPU if "FORCEPLAN_RT_CPUS" in realtime else None)  # the daemon's loop re-pins
    with (
        running_cell(
            config,
            out,
            lockstep=lockstep,
            rate=rate,
            exit_when_done=False,
            sim_args=sim_args,
            daemon_env=realtime,
        ) as cell,
        open(out / "daemon.stdout", "w") as progress,
    ):
        drain_into(cell.daemon.stdout, progress)  # a pipe nobody reads would drop lines
        cell.sim.wait(timeout=duration * 3 + 120)
        time.sleep(0.5)  # the sim's last line into sim.log
    os.sched_setaffinity(0, everywhere)
    return (out / "sim.log").read_text().strip().splitlines()[-1]


def _speed(summary: str) -> str:
    speed = _speed_of(summary)
    return "?" if speed is None else f"{speed:.1f}x real time"


def _speed_of(summary: str) -> float | None:
    m = re.search(r"\(([\d.]+) s simulated, ([\d.]+) s wall\)", summary)
    return None if not m else float(m.group(1)) / float(m.group(2))


def _speed_ratio(summary: str, baseline: str) -> str:
    ratio = _ratio_of(summary, baseline)
    return "?" if np.isnan(ratio) else f"{ratio:.2f}"


def _ratio_of(summary: str, baseline: str) -> float:
    speed, base = _speed_of(summary), _speed_of(baseline)
    return float("nan") if speed is None or not base else speed / base


def _cpu_times() -> dict[str, tuple[int, int]]:
    """Per CPU, (steal, all) jiffies from /proc/stat; empty where there is none."""
    try:
        lines = Path("/proc/stat").read_text().splitlines()
    except OSError:
        return {}
    out = {}
    for line in lines:
        name, *fields = line.split()
        if name.startswith("cpu") and name != "cpu" and len(fields) >= 8:
            values = [int(v) for v in fields[:8]]  # user nice system idle iowait irq softirq steal
            out[name] = (values[7], sum(values))
    return out


def _steal(before: dict[str, tuple[int, int]], after: dict[str, tuple[int, int]]) -> str:
    """Each CPU's share of time stolen by the hypervisor between two samples."""
    shares = []
    for cpu, (steal, total) in after.items():
        steal0, total0 = before.get(cpu, (steal, total))
        span = total - total0
        shares.append(f"{cpu} {100.0 * (steal - steal0) / span:.1f} %" if span else f"{cpu} ?")
    return ", ".join(shares) or "not reported"


def _softirq_threads() -> dict[str, tuple[int, int]]:
    """Per ksoftirqd/N thread, (ns waited for its CPU, times it ran) from its schedstat: the
    kernel's deferred interrupt work (a reply's delivery may be some) queues behind whatever
    holds that CPU."""
    out = {}
    for task in Path("/proc").glob("[0-9]*"):
        try:
            name = (task / "comm").read_text().strip()
            if name.startswith("ksoftirqd/"):
                _, waited, slices = (task / "schedstat").read_text().split()
                out[name] = (int(waited), int(slices))
        except (OSError, ValueError):
            continue
    return dict(sorted(out.items()))


def _softirq_waits(before: dict[str, tuple[int, int]], after: dict[str, tuple[int, int]]) -> str:
    runs = []
    for name, (waited, slices) in after.items():
        waited0, slices0 = before.get(name, (waited, slices))
        runs.append(f"{name} ran {slices - slices0}x, {(waited - waited0) * 1e-6:.1f} ms waiting")
    return ", ".join(runs) or "not reported"


def _wall_per_cycle(name: str, summary: str, arm: dict[str, Any]) -> str:
    """Lockstep: where a cycle's wall time went, by the sim's clock. `busy` is the sim's own
    step and send; the reply's mean latency is the sensor's part; the rest is the sim seeing
    the reply (and, over the run, its waits for the replies that never came)."""
    m = re.search(r"after (\d+) cycles .* ([\d.]+) s wall\).* busy ([\d.]+) s", summary)
    mean = arm["reply_latency_us"]["mean"]
    if not m or mean is None:
        return f"{name}: (no figures)"
    cycles, wall, busy = int(m.group(1)), float(m.group(2)), float(m.group(3))
    per_cycle, busy_us = wall / cycles * 1e6, busy / cycles * 1e6
    rest = per_cycle - busy_us - mean
    return (
        f"{name:8s} wall per cycle {per_cycle:6.0f} us = sim busy {busy_us:4.0f}"
        f" + reply (mean) {mean:4.0f} + the rest {rest:4.0f}"
    )


def _daemon_line(log: Path, marker: str) -> str:
    """The daemon log's last line holding `marker`, from the marker on."""
    lines = [line for line in log.read_text().splitlines() if marker in line]
    return lines[-1][lines[-1].index(marker) :] if lines else f"{marker}(no line in its log)"


def _daemon_table(out: Path) -> CycleTable | str:
    """The daemon's recorded cycles of rob1, or why there are none."""
    try:
        return read_recording(out / "run.mcap").cycles["rob1"]
    except (OSError, KeyError, ValueError) as exc:
        return f"no recording ({exc})"


def _own_misses(table: CycleTable, arm: dict[str, Any]) -> str:
    """Where the daemon's own misses (by the sim's count) lay in its recording: not stepped;
    stepped late (arrival to send over 3 ms, the daemon's own doing); or answered in time by
    the daemon's clock. For those, the sim's send time and the daemon's arrival time (one
    monotonic clock) tell a datagram that reached the loop late from a reply late on its
    way back."""
    listed = [(t, s) for t, s in zip(arm["own_missed_at_s"], arm["own_missed_sent_s"], strict=True)]
    listed = [(t, s) for t, s in listed if t is not None]
    if not listed:
        return "the daemon's own misses: none"
    times, sent = np.array([t for t, _ in listed]), np.array([s for _, s in listed])
    index = np.clip(np.searchsorted(table.t, times), 0, len(table.t) - 1)
    found = np.abs(table.t[index] - times) < 0.001
    late = found & (table.latency_s[index] > 0.003)
    in_time = found & ~late
    out = (
        f"the daemon's own misses ({len(times)} listed) in its recording: {int(np.sum(~found))} "
        f"not stepped, {int(np.sum(late))} stepped late (arrival to send > 3 ms), "
        f"{int(np.sum(in_time))} answered in time by its clock"
    )
    arrived = table.extra.get(ARRIVED_KEY)
    if arrived is None or not np.any(in_time):
        return out
    to_loop = (arrived[index] - sent)[in_time] * 1e3  # ms, sim's send -> daemon's callback
    to_reply = to_loop + table.latency_s[index][in_time] * 1e3  # ms, sim's send -> reply sent
    late_in = to_loop > 1.0
    late_back = ~late_in & (to_reply < 3.0)
    out += (
        f"; of those, from the sim's send to the daemon's arrival p50 {np.median(to_loop):.2f}"
        f" ms, max {to_loop.max():.2f} ms: {int(np.sum(late_in))} reached the loop over 1 ms"
        f" after the send, {int(np.sum(late_back))} others were answered within 3 ms of it"
        " (their replies were late on the way back)"
    )
    kernel = table.extra.get(KERNEL_ARRIVED_KEY)
    if kernel is None or not np.any(late_in):
        return out
    rows = index[in_time][late_in]
    to_socket = (kernel[rows] - sent[in_time][late_in]) * 1e3  # ms, sim's send -> the socket
    wake = (arrived[rows] - kernel[rows]) * 1e3  # ms, the socket -> the loop's callback
    return out + (
        f". Of the late ones, by the kernel's stamp at the daemon's socket: the sim's send to"
        f" the socket p50 {np.median(to_socket):.2f} ms ({int(np.sum(to_socket > 1.0))} over"
        f" 1 ms: the datagram left or crossed late), the socket to the loop p50"
        f" {np.median(wake):.2f} ms ({int(np.sum(wake > 1.0))} over 1 ms: the loop woke late)"
    )


def _daemon_segments(table: CycleTable) -> str:
    """The daemon's own part of each reply, by its recording's stamps: from the kernel's
    receipt at the socket to the loop (uvloop's read, the decode), and from there to the
    send (the step, the encode, the send)."""
    kernel, arrived = table.extra.get(KERNEL_ARRIVED_KEY), table.extra.get(ARRIVED_KEY)
    if kernel is None or arrived is None:
        return "daemon's segments: no kernel stamps in its recording"
    to_loop, to_send = (arrived - kernel) * 1e6, table.latency_s * 1e6
    parts = []
    for name, values in (("socket -> loop", to_loop), ("loop -> send", to_send),
                         ("socket -> send", to_loop + to_send)):  # fmt: skip
        p50, p99, p999 = np.percentile(values, [50, 99, 99.9])
        parts.append(f"{name} p50 {p50:.0f} p99 {p99:.0f} p99.9 {p999:.0f} max {values.max():.0f}")
    # The machine's own drift: the same step, second by second (a VM's speed wanders).
    second = np.floor(table.t).astype(int)
    seconds = np.unique(second)
    medians = np.array([np.median(to_send[second == s]) for s in seconds])
    p5, p50, p95 = np.percentile(medians, [5, 50, 95])
    slowest = seconds[medians > np.percentile(medians, 90)]
    tail = second[to_send > np.percentile(to_send, 99)]
    drift = (
        f"loop -> send median per second p5 {p5:.0f} p50 {p50:.0f} p95 {p95:.0f} (of the"
        f" steps over its p99, {100 * np.isin(tail, slowest).mean():.0f} % in the slowest"
        " tenth of the seconds)"
    )
    return "daemon's segments (us): " + "; ".join([*parts, drift])


def _daemon_view(table: CycleTable) -> str:
    """The daemon's own count of robot cycles it did not step (from its recording)."""
    steps = np.round(np.diff(table.t) / 0.004).astype(int)
    missed = int(np.sum(steps[steps > 1] - 1))
    lat = table.latency_s * 1e3
    return (
        f"daemon's view: {missed} of {len(table.t) + missed} robot cycles not stepped, step "
        f"latency p99 {np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms"
    )


def _print(name: str, arm: dict[str, Any]) -> None:
    lat = arm["reply_latency_us"]
    figures = "  ".join(f"{label} {_us(lat[key])}" for label, key in ROWS)
    print(
        f"{name:8s} cycles {arm['cycles']:7d}  replies {arm['replies']:7d}  "
        f"missed {arm['missed_replies']:5d} ({arm['missed_before_first_reply']:d} before the "
        f"first reply, {arm['missed_after_short_gap']:d} after a short gap)   reply latency "
        f"{figures}"
    )


def _us(value: float | None) -> str:
    return "   n/a" if value is None else f"{value:7.1f} us"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="simulated s per run")
    parser.add_argument("--rate", type=float, default=250.0, help="daemon's outer rate, Hz")
    parser.add_argument(
        "--config", type=Path, default=REPO / "configs" / "exp1_rigid_circle_long.toml"
    )
    parser.add_argument("--lockstep", action="store_true", help="both runs in lockstep")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--pin", action="store_true", help="sim on CPU 0, sensor side on 1")
    parser.add_argument("--busy-poll", action="store_true", help="the daemon's loop polls")
    parser.add_argument(
        "--echo-polls",
        action="store_true",
        help="the echo and replay clients poll their socket instead of sleeping in it",
    )
    parser.add_argument(
        "--replay",
        action="store_true",
        help="a third run: the sim answered with the daemon's recorded targets (same physics)",
    )
    parser.add_argument(
        "--rounds", type=int, default=1, help="echo then daemon, this many times (alternating)"
    )
    return parser


def one_round(args: argparse.Namespace, out: Path, realtime: dict[str, str]) -> dict[str, float]:
    """Echo, daemon (and replay): their figures printed; the round's ratios returned."""
    out.mkdir(parents=True, exist_ok=True)
    before, softirq_before = _cpu_times(), _softirq_threads()
    echo_sum = run_echo(
        args.config, args.duration, out / "echo.json", args.lockstep, args.pin, None,
        args.echo_polls,
    )  # fmt: skip
    between, softirq_between = _cpu_times(), _softirq_threads()
    daemon_sum = run_daemon(
        args.config, args.duration, out / "daemon.json", args.rate, out / "daemon",
        args.lockstep, realtime,
    )  # fmt: skip
    after, softirq_after = _cpu_times(), _softirq_threads()
    echo = json.loads((out / "echo.json").read_text())["arms"]["rob1"]
    daemon = json.loads((out / "daemon.json").read_text())["arms"]["rob1"]
    _print("echo", echo)
    _print("daemon", daemon)
    print(f"steal time (the hypervisor ran another guest): echo's run {_steal(before, between)}")
    print(f"                                               daemon's run {_steal(between, after)}")
    print(f"softirq threads: echo's run {_softirq_waits(softirq_before, softirq_between)}")
    print(f"                 daemon's run {_softirq_waits(softirq_between, softirq_after)}")
    ratios, found = [], {}
    for label, key in ROWS:
        e, d = echo["reply_latency_us"][key], daemon["reply_latency_us"][key]
        ratios.append(f"{label} {d / e:.2f}" if e and d else f"{label} n/a")
        found[f"latency {label}"] = d / e if e and d else float("nan")
    print(f"ratio daemon / echo: {'  '.join(ratios)}")
    if args.replay:
        coupled = load_experiment(args.config).cell.arms[0].j23_coupled
        targets = replay_targets(out / "daemon" / "run.mcap", coupled)
        replay_sum = run_echo(
            args.config, args.duration, out / "replay.json", args.lockstep, args.pin, targets,
            args.echo_polls,
        )  # fmt: skip
        replay = json.loads((out / "replay.json").read_text())["arms"]["rob1"]
        _print("replay", replay)
    if args.lockstep:
        print(f"speed: echo {_speed(echo_sum)}, daemon {_speed(daemon_sum)}")
        print(f"speed ratio daemon / echo: {_speed_ratio(daemon_sum, echo_sum)} (target 0.7)")
        print(_wall_per_cycle("echo", echo_sum, echo))
        print(_wall_per_cycle("daemon", daemon_sum, daemon))
        if args.replay:
            print(_wall_per_cycle("replay", replay_sum, replay))
        found["speed"] = _ratio_of(daemon_sum, echo_sum)
        if args.replay:
            print(f"speed: replay of the daemon's targets {_speed(replay_sum)}")
            print(f"speed ratio daemon / replay: {_speed_ratio(daemon_sum, replay_sum)}")
        print(f"daemon's {_daemon_line(out / 'daemon' / 'daemon.log', 'lockstep: ')}")
    print(f"daemon's {_daemon_line(out / 'daemon' / 'daemon.log', 'gc: ')}")
    table = _daemon_table(out / "daemon")  # read once: a 10-minute recording is 46 MB
    if isinstance(table, str):
        print(table)
    else:
        print(_daemon_view(table))
        print(_daemon_segments(table))
        if not args.lockstep:
            print(_own_misses(table, daemon))
    print(f"sim (echo):   {echo_sum}")
    print(f"sim (daemon): {daemon_sum}")
    if args.replay:
        print(f"sim (replay): {replay_sum}")
    return found


def main() -> None:
    args = _parser().parse_args()
    realtime = {"FORCEPLAN_RT_CPUS": str(SENSOR_CPU)} if args.pin else {}
    if args.busy_poll:
        realtime["FORCEPLAN_RT_BUSY_POLL"] = "1"
    out = args.out or Path(tempfile.mkdtemp(prefix="forceplan-reply-"))
    mode = "lockstep" if args.lockstep else "real time"
    print(f"machine: {machine()}")
    print(f"{args.config.name}, {mode}, {args.duration:g} s per run, daemon at {args.rate:g} Hz")
    print(f"daemon environment: {realtime or 'none'}; sim pinned: {args.pin}")
    print(f"echo and replay clients: {'polling' if args.echo_polls else 'blocking'} receive")
    rounds = []
    for index in range(args.rounds):
        if args.rounds > 1:
            print(f"-- round {index + 1} of {args.rounds} (load {os.getloadavg()[0]:.2f})")
        rounds.append(
            one_round(args, out if args.rounds == 1 else out / f"round{index + 1}", realtime)
        )
    if args.rounds > 1:
        for key in rounds[0]:
            values = [r[key] for r in rounds]
            listed = ", ".join(f"{v:.2f}" for v in values)
            print(f"{key} ratio daemon / echo by round: {listed}; median {np.median(values):.2f}")
    print(f"files: {out}")


if __name__ == "__main__":
    main()
