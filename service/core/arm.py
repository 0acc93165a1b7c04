"""One arm's parts, as every task uses them: kinematics, sensing, supervisor, actuation."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from forceplan.service.config import ExperimentConfig
from forceplan.service.core.actuation import ArmActuator
from forceplan.service.core.kinematics import ArmKinematics
from forceplan.service.core.sensing import ArmSensing
from forceplan.service.core.supervisor import Supervisor
from forceplan.service.core.wrench import ToolLoad, WrenchProcessor


@dataclass(eq=False)
class ArmParts:
    name: str
    kinematics: ArmKinematics
    sensing: ArmSensing
    supervisor: Supervisor
    actuator: ArmActuator
    counters: Counter[str] = field(default_factory=Counter)


def make_arm_parts(config: ExperimentConfig, name: str) -> ArmParts:
    arm = config.cell.arm(name)
    tool = config.cell.tool
    counters: Counter[str] = Counter()
    base = pin.SE3(pin.rpy.rpyToMatrix(*arm.base_rpy), np.array(arm.base_xyz))
    tcp = pin.SE3(pin.rpy.rpyToMatrix(*tool.tcp_rpy), np.array(tool.tcp_xyz))
    kinematics = ArmKinematics(config.urdf_path, base=base, tcp=tcp)
    wrench = WrenchProcessor(
        ToolLoad(mass=tool.mass, com=np.array(tool.com_xyz, dtype=float)),
        cutoff_hz=config.controller.wrench_cutoff_hz,
    )
    sensing = ArmSensing(
        kinematics, tcp.translation.copy(), tcp.rotation.copy(), wrench, counters, name
    )
    supervisor = Supervisor(name, config.safety)
    actuator = ArmActuator(
        kinematics, supervisor, config.safety, config.controller.speed_feedforward, counters
    )
    return ArmParts(name, kinematics, sensing, supervisor, actuator, counters)
