"""Bad luck in contact, over real processes: the sim frozen (SIGSTOP/SIGCONT) and the sim killed
and restarted while exp1 presses on the plane.

The daemon's watchdog faults after `safety.feedback_timeout` (0.5 s) of silence and owes a
retract. When the frozen robot comes back where it was, the retract runs first: the normal
force falls under exp1's contact threshold (0.5 N) within 1 s of robot time and no target
goes into the surface. A restarted robot (a new session, from the sim's initial joints 25 mm
above the plane) gets a hold at its own pose, never the pre-kill contact pose.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from forceplan.service.analysis.telemetry import Event, Recording, read_recording
from forceplan.service.config import load_experiment
from forceplan.service.processes import free_udp_port

from .processes import CONFIGS
from .strangers import daemon_process, robot_time_passes, sim_process, wait_progress

pytestmark = pytest.mark.integration

EXP1 = CONFIGS / "exp1_rigid_circle.toml"
CONTACT_FORCE = 0.5  # N, exp1's [task.approach].contact_force
SIM_JOINTS = np.array([-0.202065, 0.369854, 0.551979, 0.887995, 1.053626, -0.036075])
WATCHDOG = "robot feedback lost (watchdog)"


def _pressing(arms: dict[str, dict[str, float | str]]) -> bool:
    # F_d(3 s) = 1 + 9 (1 − e^−0.3) = 3.3 N: well in contact.
    return arms["rob1"]["state"] == "track" and float(arms["rob1"]["task_t"]) > 3.0


def _event(recording: Recording, kind: str, detail: str = "") -> Event:
    found = [e for e in recording.events if e.kind == kind and detail in e.detail]
    assert found, f"no {kind} event ({detail}) in {[e.kind for e in recording.events]}"
    return found[0]


def _normal() -> np.ndarray:
    surface = load_experiment(EXP1).cell.surface
    assert surface is not None
    return np.array(surface.normal)


def _stop(daemon: subprocess.Popen[str], log: Path) -> None:
    daemon.send_signal(signal.SIGTERM)
    daemon.wait(timeout=60)
    text = log.read_text()
    assert "Traceback" not in text  # stopped, not crashed
    assert "cycles; dropped" in text  # the exit line of a clean shutdown


@pytest.mark.timeout(180)
def test_a_frozen_robot_in_contact_is_retracted_first_when_it_comes_back(tmp_path: Path) -> None:
    port = free_udp_port()
    log = tmp_path / "daemon.log"
    with (
        daemon_process(EXP1, tmp_path, port, "--progress-json") as daemon,
        sim_process(EXP1, tmp_path, port, "--lockstep") as sim,
    ):
        wait_progress(log, _pressing)
        sim.send_signal(signal.SIGSTOP)
        time.sleep(1.5)  # three watchdog periods
        assert daemon.poll() is None
        sim.send_signal(signal.SIGCONT)
        robot_time_passes(log, 3.0)  # the retract (1.5 s) and a hold after it
        assert daemon.poll() is None and sim.poll() is None
        _stop(daemon, log)
    recording = read_recording(tmp_path / "run.mcap")
    table = recording.cycles["rob1"]
    fault = _event(recording, "track->fault", WATCHDOG)
    back = _event(recording, "fault->retract", "feedback back")
    _event(recording, "retract->fault", WATCHDOG)  # the retract ran to its end
    frozen = table.select(table.t <= fault.t)
    assert frozen.f[-1, 2] > 2.0  # it was pressing when the robot froze
    returned = table.select(table.t > back.t)
    assert returned.f[0, 2] > 2.0  # ... and still was when it came back
    later = returned.select(returned.t > back.t + 1.0)
    assert len(later) > 100
    assert later.f[:, 2].max() < CONTACT_FORCE  # off the surface within 1 s
    start = returned.x[0]
    assert ((returned.x_d - start) @ _normal()).min() > -1e-4  # no target into the surface
    assert (later.x[-1] - start) @ _normal() > 0.02  # retracted along the normal
    assert "motors off" not in (tmp_path / "sim.log").read_text()


@pytest.mark.timeout(180)
def test_a_robot_killed_in_contact_and_restarted_gets_a_hold_at_its_own_pose(
    tmp_path: Path,
) -> None:
    port = free_udp_port()
    log = tmp_path / "daemon.log"
    with daemon_process(EXP1, tmp_path, port, "--progress-json") as daemon:
        with sim_process(EXP1, tmp_path, port, "--lockstep", name="sim1") as first:
            wait_progress(log, _pressing)
            first.send_signal(signal.SIGKILL)
            first.wait(timeout=10)
        time.sleep(1.0)
        assert daemon.poll() is None
        with sim_process(EXP1, tmp_path, port, "--lockstep", name="sim2") as second:
            robot_time_passes(log, 2.0)
            assert daemon.poll() is None and second.poll() is None
            _stop(daemon, log)
    recording = read_recording(tmp_path / "run.mcap")
    table = recording.cycles["rob1"]
    fault = _event(recording, "track->fault", WATCHDOG)
    contact = table.select(table.t <= fault.t)
    assert contact.f[-1, 2] > 2.0  # pressing when it was killed
    sessions = [e for e in recording.events if e.kind == "link:session_started"]
    assert len(sessions) == 2
    restarted = table.select(table.t > sessions[1].t)
    assert len(restarted) > 250  # a second of the new session
    assert np.abs(restarted.q[0] - SIM_JOINTS).max() < 1e-3  # it restarted where it starts
    assert np.abs(restarted.q_d[0] - restarted.q[0]).max() < 1e-6  # its first target: a hold
    assert np.abs(restarted.q_d - SIM_JOINTS).max() < 1e-3  # and never a move
    old_contact = contact.x[-1]
    distance = np.linalg.norm(restarted.x_d - old_contact, axis=1)
    assert distance.min() > distance[0] - 1e-3  # nothing toward the old contact pose
    assert np.abs(restarted.f[:, 2]).max() < CONTACT_FORCE
    assert set(restarted.state) == {"fault"}  # until an operator acknowledges
    for name in ("sim1", "sim2"):
        assert "motors off" not in (tmp_path / f"{name}.log").read_text()
