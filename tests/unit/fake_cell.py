"""Two in-memory arms squeezing a ball between their pads (unit tests of the cooperative
logic; the real two-arm physics is `sim_robot`'s, tested over UDP elsewhere).

Each arm follows its joint target through a first-order lag. The ball's centre is the
midpoint of the pads; its force is a spring on the pads' approach, F = k (D − d) along the
line between them, which each pad's sensor reads in its own frame with the tool's weight.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forceplan.service.config import ExperimentConfig
from forceplan.service.core.cooperative_cell import CooperativeCell
from forceplan.service.core.cycle import ArmStep
from forceplan.service.core.robot import RobotMode, RobotState

CYCLE_S = 0.004
GRAVITY = np.array([0.0, 0.0, -9.81])


class FakeTwoArmCell:
    def __init__(self, config: ExperimentConfig, q0: dict[str, np.ndarray], stiffness: float):
        self.cell = CooperativeCell(config)
        self.config = config
        self.q = {name: np.array(q, dtype=float) for name, q in q0.items()}
        self.stiffness = stiffness
        assert config.cell.object is not None and config.cell.object.diameter is not None
        self.diameter = config.cell.object.diameter
        self.t = 0.0
        self.lag_s = 0.03
        self.motors_on = {name: True for name in q0}
        self.present = True  # False: the ball is gone

    def pads(self) -> dict[str, np.ndarray]:
        return {
            name: np.asarray(self.cell.arms[name].parts.kinematics.tcp_pose(q).translation)
            for name, q in self.q.items()
        }

    def squeeze(self) -> float:
        first, second = self.cell.task.arms
        pads = self.pads()
        gap = float(np.linalg.norm(pads[second] - pads[first]))
        return self.stiffness * max(0.0, self.diameter - gap) if self.present else 0.0

    def states(self) -> dict[str, RobotState]:
        first, second = self.cell.task.arms
        pads = self.pads()
        u = (pads[second] - pads[first]) / np.linalg.norm(pads[second] - pads[first])
        force = self.squeeze()
        reactions = {first: -force * u, second: force * u}
        tool = self.config.cell.tool
        states = {}
        for name, q in self.q.items():
            kin = self.cell.arms[name].parts.kinematics
            R = np.asarray(kin.tool0_pose(q).rotation)
            weight = R.T @ (tool.mass * GRAVITY)
            contact = R.T @ reactions[name]
            tcp, com = np.array(tool.tcp_xyz), np.array(tool.com_xyz)
            wrench = np.concatenate(
                (weight + contact, np.cross(com, weight) + np.cross(tcp, contact))
            )
            states[name] = RobotState(
                self.t, 1, q.copy(), wrench, self.motors_on[name], RobotMode.RUNNING
            )
        return states

    def step(self) -> dict[str, ArmStep]:
        steps = self.cell.step(self.states())
        for name, step in steps.items():
            if self.motors_on[name]:
                self.q[name] += (step.target.joints - self.q[name]) * (CYCLE_S / self.lag_s)
        self.t += CYCLE_S
        return steps

    def run(self, seconds: float) -> list[dict[str, ArmStep]]:
        return [self.step() for _ in range(round(seconds / CYCLE_S))]


def pre_grasp_joints() -> np.ndarray:
    """The sim's exp3 pre-grasp joints (pads 10 mm from the ball), the same for both arms."""
    return np.array([0.0, 0.484429, 0.808127, 0.0, -1.292556, 0.0])


__all__ = ["FakeTwoArmCell", "pin", "pre_grasp_joints"]
