"""Load identification against the sim: its tool really weighs 1.3 kg with the centre of mass
30 mm off the nominal `[cell.tool]` ([sim.tool_truth]); the arm holds still in the proposed
orientations, the readings come from the sim's Net F/T box over loopback UDP (sans-I/O
session on a plain socket, simulated time), and the fit recovers the true load."""

from __future__ import annotations

import math
import socket

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

from forceplan.adapters.netft import NetFtSession, SessionConfig
from forceplan.service.core.load_ident import fit_load, propose_orientations
from forceplan.service.core.wrench import ToolLoad, WrenchProcessor
from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.motion import SimpleCommand
from forceplan.sim_robot.netft_server import NetFtServer
from forceplan.sim_robot.scenarios import config

pytestmark = pytest.mark.integration

F64 = NDArray[np.float64]
NOMINAL_MASS, NOMINAL_COM = 1.0, np.array([0.0, 0.0, 0.08])  # exp1's [cell.tool]
TRUE_MASS, TRUE_COM = 1.3, NOMINAL_COM + np.array([0.018, -0.024, 0.0])  # 30 mm off


class Rig:
    """The sim cell stepped by the test, its box read through a real socket."""

    def __init__(self) -> None:
        cfg, urdf = config(
            {
                "sim": {
                    "netft": {"rob1": {"host": "127.0.0.1", "port": 0}},
                    "tool_truth": {"mass": TRUE_MASS, "com_xyz": TRUE_COM.tolist()},
                    "contact": {"kind": "none"},
                }
            }
        )
        self.cell = Cell(cfg, str(urdf))
        self.server = NetFtServer(self.cell)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.session = NetFtSession(SessionConfig())
        self.sock.sendto(self.session.start(0.0), self.server.box("rob1").address)

    def cycle(self, position: F64, rotation: F64) -> None:
        quat = pin.Quaternion(rotation)
        q = np.array([quat.w, quat.x, quat.y, quat.z])
        self.cell.accept(0, SimpleCommand(position=position, quaternion=q))
        self.cell.step_cycle()
        self.server.after_cycle()
        while True:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                return
            self.session.receive_datagram(data, self.cell.t)

    def hold(self, position: F64, rotation: F64, settle_s: float, read_s: float) -> F64:
        """Go there, wait, then the mean reading over `read_s` (sensor frame)."""
        for _ in range(round(settle_s / self.cell.cycle_s)):
            self.cycle(position, rotation)
        assert self.cell.feedback(0).converged, "the arm did not reach the pose"
        self.session.take(self.cell.t)  # restart the mean here
        total, n = np.zeros(6), 0
        for _ in range(round(read_s / self.cell.cycle_s)):
            self.cycle(position, rotation)
            smp = self.session.take(self.cell.t)
            assert smp is not None and smp.healthy, smp
            total += smp.mean * smp.count
            n += smp.count
        assert n >= 0.9 * read_s * 1000  # 1 kHz
        return total / n

    def r_world_sensor(self) -> F64:
        """From the robot's feedback, as the daemon sees it (tool0 = sensor; tcp_rpy = 0)."""
        w, x, y, z = self.cell.feedback(0).tcp_quaternion
        r: F64 = pin.Quaternion(w, x, y, z).toRotationMatrix()
        return r

    def close(self) -> None:
        self.sock.close()
        self.server.close()


def test_load_identification_on_the_sim_recovers_the_true_tool() -> None:
    rig = Rig()
    try:
        tcp0 = rig.cell.arms[0].tcp_world()
        lifted = tcp0.translation + np.array([0.0, 0.0, 0.15])  # free space
        poses = propose_orientations(tcp0.rotation, tilt=math.radians(35.0))
        rotations, wrenches = [], []
        for r in poses:
            wrenches.append(rig.hold(lifted, r, settle_s=2.5, read_s=0.3))
            rotations.append(rig.r_world_sensor())
            assert np.abs(rotations[-1] - r).max() < 2e-3  # where it was sent
        check = rig.hold(lifted, poses[3] @ pin.exp3(np.array([0.0, 0.0, 1.0])), 2.5, 0.3)
        r_check = rig.r_world_sensor()
    finally:
        rig.close()
    fit = fit_load(np.array(rotations), np.array(wrenches))
    assert abs(fit.mass - TRUE_MASS) < 0.02 * TRUE_MASS, fit.mass
    assert np.linalg.norm(fit.com - TRUE_COM) < 0.002, fit.com
    np.testing.assert_allclose(fit.bias[:3], [0.3, -0.2, 0.5], atol=0.05)  # [sim.ft].bias
    assert fit.residual_force_rms < 0.05
    # the identified load brings the free-space reading back within the noise, the
    # nominal one does not (tare at the first pose, check at an orientation not in the fit)
    for load, lo, hi in ((fit.tool, 0.0, 0.1), (ToolLoad(NOMINAL_MASS, NOMINAL_COM), 1.0, 9.0)):
        proc = WrenchProcessor(load, cutoff_hz=math.inf)
        proc.tare(wrenches[0], rotations[0])
        left = float(np.linalg.norm(proc.process(check, r_check, 0.0)[:3]))
        assert lo <= left < hi, (load.mass, left)
