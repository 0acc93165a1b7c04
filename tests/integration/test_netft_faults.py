"""Sensor faults mid-contact, end to end: the daemon and the sim as two processes in lockstep,
rob1's force from the sim's Net F/T box (configs/exp1_rigid_circle_netft.toml). The box's
stream stops, freezes, sets a status bit or comes 50 ms late while the arm tracks the circle:
the daemon faults the arm naming the problem, retracts off the surface, and nothing crashes."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest

from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.config import load_experiment
from forceplan.service.processes import free_udp_port

from .processes import CONFIGS, progress, running_cell

pytestmark = pytest.mark.integration

FAULT_AT_S = 12.0  # sim time: contact at ≈ 5.9 s, tracking from ≈ 6.9 s (1 s settle)
FAULT_FOR_S = 1.0  # then the box is healthy again, so the force after the retract is real
CONTACT_FORCE = 0.5  # N, [task.approach].contact_force
HOLD_UNTIL_S = 15.0  # faulted and holding, the box healthy again: the force is read again


def _config(tmp_path: Path, fault: str) -> Path:
    """The netft exp1 on a free RDT port, 20 s of task, one fault of the box."""
    text = (CONFIGS / "exp1_rigid_circle_netft.toml").read_text()
    urdf = (CONFIGS / "robots" / "irb2400.urdf").resolve()
    text = text.replace('urdf = "robots/irb2400.urdf"', f'urdf = "{urdf}"')
    text = text.replace("duration = 60.0", "duration = 20.0")
    assert text.count("port = 49152") == 2  # the daemon's source and the sim's box
    text = text.replace("port = 49152", f"port = {free_udp_port()}")
    # The robot-feedback watchdog waits in wall time; in lockstep on a loaded machine the sim
    # can stall longer than 0.5 s between cycles, which is not what this test is about.
    text = text.replace("feedback_timeout = 0.5", "feedback_timeout = 3.0")
    text += (
        f'\n[[sim.netft.rob1.faults]]\nkind = "{fault}"\nat_s = {FAULT_AT_S}\n'
        f"duration_s = {FAULT_FOR_S}\n"
    )
    path = tmp_path / f"exp1_netft_{fault}.toml"
    path.write_text(text)
    return path


@pytest.mark.timeout(300)
@pytest.mark.parametrize(
    ("fault", "named"),
    [
        ("stop", "netft: stale"),
        ("freeze", "netft: frozen"),
        ("status", "netft: status 0x80000000"),
        ("delay", "netft: delayed"),
    ],
)
def test_a_sensor_fault_mid_contact_faults_the_arm_and_retracts(
    tmp_path: Path, fault: str, named: str
) -> None:
    config = _config(tmp_path, fault)
    out = tmp_path / "run"
    with running_cell(config, out, exit_when_done=False) as cell:
        for arms in progress(cell, timeout=250):
            if arms["rob1"]["state"] == "fault" and arms["rob1"]["t"] > HOLD_UNTIL_S:
                break
            assert arms["rob1"]["state"] != "done", "the task ended without a fault"
        else:
            pytest.fail("the arm never faulted")
        assert cell.daemon.poll() is None and cell.sim.poll() is None  # both alive, holding
        cell.daemon.send_signal(signal.SIGTERM)
        assert cell.daemon.wait(timeout=60) == 1  # its own clean exit, reporting the fault
        assert cell.sim.poll() is None
        cell.sim.send_signal(signal.SIGTERM)
        assert cell.sim.wait(timeout=30) == 0
    for log in ("daemon.log", "sim.log"):
        assert "Traceback" not in (out / log).read_text(), log

    recording = read_recording(out / "run.mcap")
    assert recording.complete
    events = [(e.t, e.kind, e.detail) for e in recording.events if e.arm == "rob1"]
    kinds = [kind for _, kind, _ in events]
    assert kinds[-3:] == ["contact->track", "track->retract", "retract->fault"], events
    t_fault, _, reason = events[-2]
    assert "force signal lost or stale" in reason and named in reason, reason
    # faulted soon after the fault began: the watchdog's 50 ms, a 50 ms delay, robot cycles
    assert FAULT_AT_S < t_fault < FAULT_AT_S + 0.2, events
    assert events[-1][2] == reason  # the retract finished, then the fault was declared

    table = recording.cycles["rob1"]
    surface = load_experiment(config).cell.surface
    assert surface is not None
    height = (table.x - np.array(surface.point)) @ np.array(surface.normal)
    assert height[-1] > 0.02  # off the plane
    after = (table.state == "fault") & (table.t > FAULT_AT_S + FAULT_FOR_S + 0.2)
    assert after.sum() > 100, "the daemon stopped before the box was healthy again"
    assert np.abs(table.f[after, 2]).max() < CONTACT_FORCE  # out of contact, read again
    log = (out / "daemon.log").read_text()
    assert f"{named.removeprefix('netft: ')}" in log and "healthy again" in log
