"""EGM over UDP, robot side: one socket per arm, `adapters.egm.RobotSession` for the protocol.

As on a real controller the robot is the UDP client and speaks first: every cycle it sends
EgmRobot to the sensor's address whether or not anything answers, and takes the newest queued
EgmSensor (other peers' datagrams are dropped as "foreign_peer"). Blocking-free sockets;
the runner waits on `fileno_list()` with select. On Linux each reply's arrival time is the
kernel's receive timestamp (SO_TIMESTAMPNS), so the robot-side reply latency does not include
the sim's own wake-up; elsewhere it is the time of the read.
"""

from __future__ import annotations

import socket
import struct
import sys
import time
from collections import Counter
from dataclasses import replace

from forceplan.adapters.clocks import monotonic_minus_realtime_ns, realtime_to_monotonic
from forceplan.adapters.egm import CommandReceived, Dropped, RobotSession, SensorCommand
from forceplan.adapters.egm.axes import from_abb_axes, to_abb_axes
from forceplan.sim_robot.arm import ArmFeedback
from forceplan.sim_robot.config import SimFile
from forceplan.sim_robot.motion import Command
from forceplan.sim_robot.transport import Endpoint, Received, feedback_fields

_MAX_DATAGRAM = 65536
_MAX_DRAIN = 256  # datagrams per arm per poll: a flood cannot starve the physics
# Linux's SO_TIMESTAMPNS (asm-generic value; Python does not export it): a struct timespec of
# CLOCK_REALTIME per datagram, as ancillary data of type SCM_TIMESTAMPNS (the same number).
_SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct("@qq")


def _enable_timestamps(sock: socket.socket) -> bool:
    if sys.platform != "linux":
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def _kernel_time(ancdata: list[tuple[int, int, bytes]]) -> tuple[int, int] | None:
    """The receive timestamp (CLOCK_REALTIME, s and ns) in a datagram's ancillary data, or
    None."""
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = _TIMESPEC.unpack_from(data)
            return sec, nsec
    return None


class EgmUdpTransport:
    def __init__(self, cfg: SimFile, sensors: list[Endpoint]) -> None:
        self.names = [a.name for a in cfg.cell.arms]
        # ABB axis angles on the wire for parallel-linkage arms (adapters/egm/axes.py).
        self.coupled = [a.j23_coupled for a in cfg.cell.arms]
        self.sensors = [(s.host, s.port) for s in sensors]
        self.socks: list[socket.socket] = []
        self.sessions: list[RobotSession] = []
        self.timestamps: list[bool] = []  # per arm: kernel receive timestamps are on
        self._drops: Counter[str] = Counter()
        try:
            for arm, (host, port) in zip(cfg.cell.arms, self.sensors, strict=True):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.socks.append(s)
                # The robot sends from the port its [cell.arms] robot_address names, if any.
                local = arm.robot.port or 0
                s.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else host, local))
                s.setblocking(False)
                self.timestamps.append(_enable_timestamps(s))
                addr = (socket.gethostbyname(host), port)
                self.sessions.append(RobotSession(sensor_addr=addr))
        except OSError:
            self.close()
            raise
        self.sensors = [(socket.gethostbyname(h), p) for h, p in self.sensors]

    def fileno_list(self) -> list[int]:
        return [s.fileno() for s in self.socks]

    def send(self, arm: int, fb: ArmFeedback, now: float, utilization: float) -> float | None:
        fields = feedback_fields(fb, utilization)
        if self.coupled[arm]:
            fields["joints"] = to_abb_axes(fb.joints, j23_coupled=True)
            if fb.planned_joints is not None:
                fields["planned_joints"] = to_abb_axes(fb.planned_joints, j23_coupled=True)
        data = self.sessions[arm].build_feedback(now, **fields)
        sent = time.monotonic()
        try:
            self.socks[arm].sendto(data, self.sensors[arm])
        except OSError:  # e.g. ICMP port unreachable reported on a later send: keep going
            self._drops["send_error"] += 1
            return None
        return sent

    def poll(self, now: float) -> Received:
        n = len(self.socks)
        replied = [False] * n
        commands: list[Command | None] = [None] * n
        arrivals: list[tuple[int, float]] = []
        # Kernel stamps are CLOCK_REALTIME: onto the monotonic clock with one offset reading
        # per poll, taken only once a stamped reply is there (a lockstep wait polls in a loop).
        to_monotonic: int | None = None
        for i, (s, session) in enumerate(zip(self.socks, self.sessions, strict=True)):
            for _ in range(_MAX_DRAIN):
                try:
                    data, addr, at = self._receive(i, s)
                except BlockingIOError:
                    break
                except OSError:  # ICMP errors surface here on Linux
                    self._drops["recv_error"] += 1
                    continue
                answered = False
                for ev in session.receive_datagram(data, addr, now):
                    if isinstance(ev, CommandReceived):
                        commands[i] = _to_urdf(ev.command) if self.coupled[i] else ev.command
                        answered = True
                    elif isinstance(ev, Dropped) and ev.reason != "foreign_peer":
                        answered = True  # counted by the session; still a reply
                if not answered:
                    continue
                replied[i] = True
                if at is None:
                    arrivals.append((i, time.monotonic()))
                    continue
                if to_monotonic is None:
                    to_monotonic = monotonic_minus_realtime_ns()
                arrivals.append((i, realtime_to_monotonic(*at, to_monotonic)))
        return Received(replied, commands, arrivals)

    def _receive(
        self, arm: int, s: socket.socket
    ) -> tuple[bytes, tuple[str, int], tuple[int, int] | None]:
        """One datagram, its source and its kernel receive time (CLOCK_REALTIME) if known."""
        if not self.timestamps[arm]:
            data, addr = s.recvfrom(_MAX_DATAGRAM)
            return data, addr, None
        data, ancdata, _flags, addr = s.recvmsg(_MAX_DATAGRAM, 64)
        return data, addr, _kernel_time(ancdata)

    def restart(self, arm: int) -> None:
        self.sessions[arm].restart()

    def describe(self) -> list[str]:
        out = []
        for name, s, (host, port) in zip(self.names, self.socks, self.sensors, strict=True):
            lh, lp = s.getsockname()[:2]
            out.append(f"arm {name}: EGM robot side udp://{lh}:{lp} -> sensor udp://{host}:{port}")
        return out

    @property
    def drops(self) -> Counter[str]:
        total = Counter(self._drops)
        for s in self.sessions:
            total.update(s.drops)
        return total

    def close(self) -> None:
        for s in self.socks:
            s.close()
        self.socks = []


def _to_urdf(command: SensorCommand) -> SensorCommand:
    """A command in ABB axis angles, in URDF joint angles (positions and speeds alike)."""
    joints, speeds = command.joints, command.joint_speeds
    return replace(
        command,
        joints=None if joints is None else from_abb_axes(joints, j23_coupled=True),
        joint_speeds=None if speeds is None else from_abb_axes(speeds, j23_coupled=True),
    )
