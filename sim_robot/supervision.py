"""Motion supervision of the closed controller: joint limits, speed limits and collisions.

A violation is a protective stop: motors off (brakes hold the joints), the EGM session ends with
an MCI error, CollisionInfo.collsionTriggered is set for collisions. The stop latches (a real
controller needs an operator's acknowledgement; here: restart the sim).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from forceplan.sim_robot.config import SupervisionConfig

F64 = NDArray[np.float64]


class Supervisor:
    def __init__(self, cfg: SupervisionConfig, lower: F64, upper: F64, vmax: F64) -> None:
        self.f_max = cfg.collision_force_n
        self.tau_max = cfg.collision_torque_nm
        self.lower = lower - cfg.joint_margin_rad
        self.upper = upper + cfg.joint_margin_rad
        self.vmax = vmax * cfg.speed_factor

    def collision(self, f_norm: float, tau_ext: F64) -> str | None:
        """Checked every physics step while in contact."""
        if f_norm > self.f_max:
            return "collision_force"
        # in floats: a fifth of np.abs(...).max()'s cost, at the physics rate in contact
        if max(map(abs, tau_ext.tolist())) > self.tau_max:
            return "collision_torque"
        return None

    def limits(self, q: F64, v: F64) -> str | None:
        """Checked once per cycle."""
        if (q < self.lower).any() or (q > self.upper).any():
            return "joint_position_limit"
        if (np.abs(v) > self.vmax).any():
            return "joint_speed_limit"
        return None
