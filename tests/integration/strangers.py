"""Attack tooling for the integration tests and the fuzz benchmark: a stranger that speaks EGM's
robot side from its own UDP port, and the daemon and the sim started one at a time.

A `Stranger` sends valid-looking `EgmRobot` datagrams (built with the real codec) at the
daemon's EGM port and counts every datagram the daemon sends back: a target sent to a
stranger is a target the real robot did not get.
"""

from __future__ import annotations

import ast
import json
import os
import re
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from forceplan.adapters.egm import EgmDecodeError, RobotSession, SensorCommand, decode_sensor
from forceplan.adapters.egm.axes import to_abb_axes
from forceplan.adapters.egm.messages import MciState, MotorState
from forceplan.service.processes import REPO_ROOT, drain_into, stop_process, wait_ready

FloatArray = np.ndarray
CYCLE_S = 0.004  # the robot's EGM period
# A pose far from exp1's start (rad, URDF): a target computed for it would be ~0.5 rad away
# from the sim's own joints.
STRANGER_JOINTS = np.array([0.4, 0.1, 0.2, 0.5, 0.5, 0.5])


class Stranger:
    """Someone on the robot's network who is not the robot, with a socket of its own."""

    def __init__(self, daemon_port: int, joints: FloatArray = STRANGER_JOINTS) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port: int = self.sock.getsockname()[1]
        self.target = ("127.0.0.1", daemon_port)
        self.joints = np.asarray(joints, dtype=float)
        self.session = RobotSession()
        self.sent = 0
        self._t = 0.0

    def feedback(
        self, *, motors: MotorState = MotorState.ON, mci: MciState = MciState.RUNNING
    ) -> bytes:
        """The next feedback of this stranger's own session (seqno +1, tm +4 ms)."""
        data = self.session.build_feedback(
            self._t,
            joints=to_abb_axes(self.joints, j23_coupled=True),
            tcp_position=np.array([0.9, 0.0, 0.8]),
            tcp_quaternion=np.array([0.0, 1.0, 0.0, 0.0]),
            measured_force=np.zeros(6),
            motor_state=motors,
            mci_state=mci,
        )
        self._t += CYCLE_S
        return data

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)
        self.sent += 1

    def singles(self, count: int, every: float = 0.02) -> None:
        """`count` lone valid feedbacks, each of a fresh session (seqno 0): none follows
        another, so none is a stream."""
        for _ in range(count):
            self.session.restart()
            self.send(self.feedback())
            time.sleep(every)

    def stream(self, count: int, period: float = CYCLE_S) -> None:
        """`count` consecutive plausible feedbacks (motors on, MCI running, seqno +1, tm +4 ms)
        at the robot's rate."""
        for _ in range(count):
            self.send(self.feedback())
            time.sleep(period)

    def replies(self) -> list[SensorCommand | None]:
        """Everything the daemon sent this stranger so far (None: undecodable)."""
        out: list[SensorCommand | None] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            try:
                out.append(decode_sensor(data))
            except EgmDecodeError:
                out.append(None)

    def close(self) -> None:
        self.sock.close()


# ------------------------------------------------------------------------------ processes


def _spawn(command: list[str], log: IO[str]) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=log, text=True, env=env, cwd=REPO_ROOT
    )


@contextmanager
def daemon_process(
    config: Path, out_dir: Path, port: int, *args: str
) -> Iterator[subprocess.Popen[str]]:
    """`forceplan run CONFIG` on `port`, logging into out_dir/daemon.log; stopped on exit."""
    out_dir.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "forceplan.service.cli", "run", str(config)]
    command += ["--out", str(out_dir), "--port", str(port), *args]
    with open(out_dir / "daemon.log", "w") as log:
        daemon = _spawn(command, log)
        try:
            wait_ready(daemon, "the daemon", log)
            drain_into(daemon.stdout, log)
            yield daemon
        finally:
            stop_process(daemon)


@contextmanager
def sim_process(
    config: Path, out_dir: Path, port: int, *args: str, name: str = "sim"
) -> Iterator[subprocess.Popen[str]]:
    """`forceplan sim CONFIG --sensor 127.0.0.1:port --ideal-world ARGS`, logging into
    out_dir/NAME.log. The ideal world (the cell as drawn): the tests' figures are the
    drawing's, and the sim costs less on a loaded machine."""
    command = [sys.executable, "-m", "forceplan.sim_robot", str(config)]
    command += ["--sensor", f"127.0.0.1:{port}", "--ideal-world", *args]
    with open(out_dir / f"{name}.log", "w") as log:
        sim = _spawn(command, log)
        try:
            wait_ready(sim, "the sim", log)
            drain_into(sim.stdout, log)
            yield sim
        finally:
            stop_process(sim)


def sim_port(log_text: str) -> int:
    """The sim's own EGM port, from the line it prints before READY."""
    found = re.search(r"EGM robot side udp://[\d.]+:(\d+)", log_text)
    assert found, "the sim did not say where it sends from"
    return int(found.group(1))


def with_robot_address(config: Path, address: str, folder: Path) -> Path:
    """A copy of an experiment file in `folder` whose arm admits only `address`."""
    text = config.read_text()
    urdf = (config.parent / "robots" / "irb2400.urdf").resolve()
    text = text.replace('urdf = "robots/irb2400.urdf"', f'urdf = "{urdf}"')
    text = text.replace("egm_port = 6511", f'egm_port = 6511\nrobot_address = "{address}"')
    path = folder / f"robot_address_{config.name}"
    path.write_text(text)
    return path


def exited(processes: Sequence[subprocess.Popen[str]]) -> list[int | None]:
    return [p.poll() for p in processes]


def wait_progress(
    log: Path, done: Callable[[dict[str, Any]], bool], timeout: float = 60.0
) -> dict[str, Any]:
    """The first progress line (`--progress-json`, per arm) in the daemon's log for which
    `done` is true; fails after `timeout` s."""
    deadline = time.monotonic() + timeout
    seen = 0
    while time.monotonic() < deadline:
        lines = log.read_text().splitlines()
        for line in lines[seen:]:
            if line.startswith('{"progress"'):
                arms: dict[str, Any] = json.loads(line)["progress"]
                if done(arms):
                    return arms
        seen = len(lines)
        time.sleep(0.05)
    raise AssertionError(f"no progress line in {log} satisfied the condition in {timeout} s")


def robot_time_passes(log: Path, seconds: float, timeout: float = 60.0) -> float:
    """Wait until the daemon has stepped `seconds` of robot time beyond its newest progress
    line (a loaded machine may stall the sim; robot time is what the physics sees)."""
    lines = [line for line in log.read_text().splitlines() if line.startswith('{"progress"')]
    since = json.loads(lines[-1])["progress"]["rob1"]["t"] if lines else 0.0
    arms = wait_progress(log, lambda arms: arms["rob1"]["t"] >= since + seconds, timeout)
    return float(arms["rob1"]["t"])


def exit_drops(log_text: str, arm: str = "rob1") -> dict[str, int]:
    """The drop counters of the daemon's exit line (`rob1: N cycles; dropped {...}; ...`)."""
    found = re.search(rf"{arm}: \d+ cycles; dropped (\{{.*?\}}|nothing);", log_text)
    assert found, "the daemon logged no exit line"
    text = found.group(1)
    drops: dict[str, int] = {} if text == "nothing" else ast.literal_eval(text)
    return drops
