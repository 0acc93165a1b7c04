"""An in-memory robot for unit tests of the control logic (no sockets, virtual time).

The arm follows its joint target through a first-order lag; a spring plane gives the contact
force, which a noiseless sensor reports in the tool0 frame with the tool's weight and a bias.
Real physics and the real wire are tested against `sim_robot` over UDP elsewhere.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forceplan.adapters.egm.messages import MciState, MotorState, RobotFeedback
from forceplan.service.core.cycle import ArmController, StepOutput

CYCLE_S = 0.004
GRAVITY = np.array([0.0, 0.0, -9.81])


class FakeRobot:
    def __init__(
        self,
        controller: ArmController,
        q0: np.ndarray,
        *,
        stiffness: float = 1.0e5,
        lag_s: float = 0.03,
        bias: np.ndarray | None = None,
    ) -> None:
        self.controller = controller
        self.q = np.array(q0, dtype=float)
        self.stiffness = stiffness
        self.lag_s = lag_s
        self.bias = np.zeros(6) if bias is None else bias
        surface = controller.config.cell.surface
        assert surface is not None
        self.point = np.array(surface.point)
        self.normal = np.array(surface.normal)
        self.tool = controller.config.cell.tool
        self.cycle = 0
        self.motor_state = MotorState.ON
        self.force_valid = True
        self.surface_present = True

    def contact_force_world(self) -> np.ndarray:
        """The force of the surface on the tool, world frame."""
        x = self.controller.kinematics.tcp_pose(self.q).translation
        depth = float((self.point - x) @ self.normal)
        if not self.surface_present or depth <= 0.0:
            return np.zeros(3)
        return self.stiffness * depth * self.normal

    def feedback(self) -> RobotFeedback:
        tool0 = self.controller.kinematics.tool0_pose(self.q)
        R = np.asarray(tool0.rotation)
        weight = R.T @ (self.tool.mass * GRAVITY)
        com = np.array(self.tool.com_xyz)
        contact = R.T @ self.contact_force_world()
        tcp = np.array(self.tool.tcp_xyz)
        wrench = np.concatenate((weight + contact, np.cross(com, weight) + np.cross(tcp, contact)))
        measured = wrench + self.bias if self.force_valid else np.full(6, np.nan)
        tcp_pose = self.controller.kinematics.tcp_pose(self.q)
        quat = pin.Quaternion(tcp_pose.rotation)
        return RobotFeedback(
            seqno=self.cycle,
            time_ms=self.cycle * 4,
            joints=self.q.copy(),
            tcp_position=np.asarray(tcp_pose.translation).copy(),
            tcp_quaternion=np.array([quat.w, quat.x, quat.y, quat.z]),
            motor_state=self.motor_state,
            mci_state=MciState.RUNNING,
            measured_force=measured,
        )

    def apply(self, out: StepOutput) -> None:
        self.q = self.q + (out.joints - self.q) * (CYCLE_S / self.lag_s)
        self.cycle += 1

    def run(self, seconds: float) -> list[StepOutput]:
        outputs = []
        for _ in range(round(seconds / CYCLE_S)):
            out = self.controller.step(self.feedback())
            self.apply(out)
            outputs.append(out)
        return outputs
