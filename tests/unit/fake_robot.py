"""An in-memory robot for unit tests of the control logic (no sockets, virtual time).

The arm follows its joint target through a first-order lag; a spring plane gives the contact
force, which a noiseless sensor reports in the tool0 frame with the tool's weight and a bias.
It speaks the core's `RobotState`/`ArmTarget` directly. The tool it really carries may differ
from the configured one (`tool_mass`, `tool_com`), as a real tool's does. Real physics and the
real wire are tested against `sim_robot` over UDP elsewhere.
"""

from __future__ import annotations

import numpy as np

from forceplan.service.core.cycle import ArmCycle, ArmStep, StepRecord
from forceplan.service.core.robot import ArmTarget, RobotMode, RobotState

CYCLE_S = 0.004
GRAVITY = np.array([0.0, 0.0, -9.81])


class FakeRobot:
    def __init__(
        self,
        controller: ArmCycle,
        q0: np.ndarray,
        *,
        stiffness: float = 1.0e5,
        lag_s: float = 0.03,
        bias: np.ndarray | None = None,
        force_noise: float = 0.0,
        tool_mass: float | None = None,
        tool_com: np.ndarray | None = None,
    ) -> None:
        self.controller = controller
        self.q = np.array(q0, dtype=float)
        self.stiffness = stiffness
        self.lag_s = lag_s
        self.bias = np.zeros(6) if bias is None else bias
        self.force_noise = force_noise
        self._rng = np.random.default_rng(7)
        surface = controller.config.cell.surface
        assert surface is not None
        self.point = np.array(surface.point)
        self.normal = np.array(surface.normal)
        self.tool = controller.config.cell.tool
        self.tool_mass = self.tool.mass if tool_mass is None else tool_mass
        self.tool_com = np.array(self.tool.com_xyz if tool_com is None else tool_com, dtype=float)
        self.t = 0.0
        self.epoch = 1
        self.motors_on = True
        self.mode = RobotMode.RUNNING
        self.force_valid = True
        self.surface_present = True

    def contact_force_world(self) -> np.ndarray:
        """The force of the surface on the tool, world frame."""
        x = self.controller.kinematics.tcp_pose(self.q).translation
        depth = float((self.point - x) @ self.normal)
        if not self.surface_present or depth <= 0.0:
            return np.zeros(3)
        return self.stiffness * depth * self.normal

    def state(self) -> RobotState:
        tool0 = self.controller.kinematics.tool0_pose(self.q)
        R = np.asarray(tool0.rotation)
        weight = R.T @ (self.tool_mass * GRAVITY)
        com = self.tool_com
        contact = R.T @ self.contact_force_world()
        tcp = np.array(self.tool.tcp_xyz)
        wrench = np.concatenate((weight + contact, np.cross(com, weight) + np.cross(tcp, contact)))
        wrench[:3] += self._rng.normal(0.0, self.force_noise, 3) if self.force_noise else 0.0
        measured = wrench + self.bias if self.force_valid else np.full(6, np.nan)
        return RobotState(
            t=self.t,
            epoch=self.epoch,
            joints=self.q.copy(),
            wrench=measured,
            motors_on=self.motors_on,
            mode=self.mode,
        )

    def apply(self, target: ArmTarget) -> None:
        if self.motors_on:
            self.q = self.q + (target.joints - self.q) * (CYCLE_S / self.lag_s)
        self.t += CYCLE_S

    def step(self) -> ArmStep:
        step = self.controller.step(self.state())
        self.apply(step.target)
        return step

    def run(self, seconds: float) -> list[StepRecord]:
        return [self.step().record for _ in range(round(seconds / CYCLE_S))]
