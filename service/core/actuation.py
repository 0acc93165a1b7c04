"""Act: a Cartesian reference → reference limits → IK → the joint target sent to the robot.

The last stage of a cycle. It owns what is commanded (the held joint target and its pose), so
holding is one call: `hold(state)` latches the robot's measured pose, which is what every new
robot session and every fault starts from, never a target computed earlier.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Final

import numpy as np

from forceplan.service.config import SafetyConfig
from forceplan.service.core.kinematics import ArmKinematics, IkOptions
from forceplan.service.core.robot import ArmTarget, FloatArray
from forceplan.service.core.rotations import quaternion_wxyz
from forceplan.service.core.sensing import ArmState
from forceplan.service.core.supervisor import Supervisor

# The per-cycle solve converges at 0.1 um and 1 urad (the solver defaults to 1e-9 for both).
_IK_OPTIONS = IkOptions(position_tol=1e-7, rotation_tol=1e-6)


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class Reference:
    """What a phase asks for at an outer step.

    x_0: the nominal position (the task's path), x_d: the commanded position (x_0 plus the
    force law's correction), R_d: the commanded TCP rotation, velocity: the nominal speed for
    feed-forward (m/s), f_d: the desired force in the task frame (N)."""

    x_0: Final[FloatArray]
    x_d: Final[FloatArray]
    R_d: Final[FloatArray]
    velocity: Final[FloatArray]
    f_d: Final[FloatArray]


class ArmActuator:
    """Limits, IK and the held joint target of one arm."""

    def __init__(
        self,
        kinematics: ArmKinematics,
        supervisor: Supervisor,
        safety: SafetyConfig,
        speed_feedforward: bool,
        counters: Counter[str],
    ) -> None:
        self.kinematics = kinematics
        self._supervisor = supervisor
        self._safety = safety
        self._speed_feedforward = speed_feedforward
        self._counters = counters
        self.q_d = np.zeros(6)
        self.x_d = np.zeros(3)
        self.R_d = np.eye(3)
        self.velocity = np.zeros(3)
        self._qd_ff: FloatArray | None = None
        self._ik_failures = 0
        # (R_d's rows, its quaternion): the quaternion of the last R_d sent
        self._quaternion: tuple[list[list[float]], FloatArray] | None = None

    def hold(self, state: ArmState) -> None:
        """Command the robot's measured pose, with no feed-forward."""
        self.q_d = state.q.copy()
        self.x_d = state.x.copy()
        self.R_d = state.R.copy()
        self.velocity = np.zeros(3)
        self._qd_ff = None
        self._ik_failures = 0

    def move(self, reference: Reference, dt: float, *, check_workspace: bool = True) -> str | None:
        """Rate-limit the reference and check the workspace; a problem leaves it unchanged.
        (A retract skips the workspace check: moving off the surface is always allowed.)"""
        limited = self._supervisor.limit_step(self.x_d, reference.x_d, max(dt, 1e-3))
        if limited is not reference.x_d:
            self._counters["reference_rate_limited"] += 1
        problem = self._supervisor.outside_workspace(limited) if check_workspace else None
        if problem:
            return problem
        self.x_d = limited
        self.R_d = reference.R_d
        self.velocity = reference.velocity
        return None

    def solve(self) -> str | None:
        """IK for the current reference. On failure the last joint target is held; after
        `max_ik_failures` in a row the reason is returned for the caller to fault."""
        result = self.kinematics.ik_pose(self.R_d, self.x_d, self.q_d, _IK_OPTIONS)
        if not result.ok:
            self._ik_failures += 1
            self._counters[f"ik_{result.reason}"] += 1
            self._qd_ff = None
            if self._ik_failures >= self._safety.max_ik_failures:
                return f"IK failed {self._ik_failures} times ({result.reason})"
            return None
        self._ik_failures = 0
        self.q_d = result.q
        if self._speed_feedforward:
            self._qd_ff = self.kinematics.joint_speeds(result.q, self.velocity)
        else:
            self._qd_ff = None
        return None

    def stop_feedforward(self) -> None:
        self.velocity = np.zeros(3)
        self._qd_ff = None

    def target(self) -> ArmTarget:
        return ArmTarget(
            joints=self.q_d.copy(),
            joint_speeds=self._qd_ff,
            position=self.x_d.copy(),
            quaternion=self._quaternion_wxyz(),
            cartesian_speeds=np.array((*self.velocity.tolist(), 0.0, 0.0, 0.0)),
        )

    def _quaternion_wxyz(self) -> FloatArray:
        """R_d's quaternion, converted again only when R_d changes (a task holds R_d)."""
        rows = self.R_d.tolist()
        if self._quaternion is None or rows != self._quaternion[0]:
            self._quaternion = (rows, quaternion_wxyz(self.R_d))
        return self._quaternion[1].copy()
