"""Sense: one arm's robot state and F/T reading → an `ArmState` in SI, world and task frames.

The first stage of a cycle. It runs forward kinematics, the wrench processing (tare, tool
weight, low-pass) and the sensor → task frame transform, and keeps the time of the newest
valid force sample so that later stages can tell a fresh force from a stale one.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import Final

import numpy as np

from forceplan.service.core.kinematics import ArmKinematics
from forceplan.service.core.robot import FloatArray, RobotMode, RobotState
from forceplan.service.core.wrench import WrenchProcessor

log = logging.getLogger("forceplan.sensing")


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class ArmState:
    """One arm this cycle, in SI.

    Attributes:
        t, epoch: robot time (s) and robot session, from `RobotState`.
        q: measured joints, rad. x, R: the TCP's position (m) and rotation in the world.
        R_world_sensor: the F/T sensor frame (tool0) in the world.
        force: the force the tool applies, N, in the task frame (t1, t2, z); z is the
            contact normal into the surface, so a positive force[2] presses.
        force_t: robot time of the newest valid force sample (None: none yet).
        force_problem: why the newest reading had no valid force, if its source said.
        raw_wrench: this cycle's reading as the sensor gave it (sensor frame, environment on
            tool, bias and tool weight in it; N, N·m), None when missing or not finite.
        motors_on, mode: the robot's own state.
    """

    t: Final[float]
    epoch: Final[int]
    q: Final[FloatArray]
    x: Final[FloatArray]
    R: Final[FloatArray]
    R_world_sensor: Final[FloatArray]
    force: Final[FloatArray]
    force_t: Final[float | None]
    force_problem: Final[str | None]
    motors_on: Final[bool]
    mode: Final[RobotMode]
    raw_wrench: Final[FloatArray | None] = None

    @property
    def normal_force(self) -> float:
        return float(self.force[2])

    def force_age(self) -> float:
        return float("inf") if self.force_t is None else self.t - self.force_t


class ArmSensing:
    """Turns `RobotState` into `ArmState`; the task sets `R_task`, an operator asks a tare."""

    def __init__(
        self,
        kinematics: ArmKinematics,
        tcp_in_tool0: FloatArray,
        R_tool0_tcp: FloatArray,
        wrench: WrenchProcessor,
        counters: Counter[str],
        name: str,
    ) -> None:
        self.kinematics = kinematics
        self.wrench = wrench
        self.R_task = np.eye(3)
        self._tcp_in_tool0 = tcp_in_tool0
        self._R_tool0_tcp = R_tool0_tcp
        self._counters = counters
        self._name = name
        self._force = np.zeros(3)
        self._force_t: float | None = None
        self._tare_requested = False
        self._epoch: int | None = None

    def request_tare(self) -> None:
        """Take the next valid sample as the sensor's bias (at rest, out of contact)."""
        self._tare_requested = True

    def sense(self, robot: RobotState) -> ArmState:
        if robot.epoch != self._epoch:  # a new robot session: no force of its own seen yet
            self._epoch = robot.epoch
            self.wrench.restart_filter()
            self._force_t = None
        q = np.asarray(robot.joints, dtype=float)
        tool0 = self.kinematics.tool0_pose(q)
        R_world_sensor = np.asarray(tool0.rotation)
        x = np.asarray(tool0.act(self._tcp_in_tool0))
        raw = _finite(robot.wrench)
        self._update_force(raw, robot, R_world_sensor)
        return ArmState(
            t=robot.t,
            epoch=robot.epoch,
            q=q,
            x=x,
            R=R_world_sensor @ self._R_tool0_tcp,
            R_world_sensor=R_world_sensor,
            force=self._force.copy(),
            force_t=self._force_t,
            force_problem=robot.wrench_problem,
            motors_on=robot.motors_on,
            mode=robot.mode,
            raw_wrench=raw,
        )

    def _update_force(
        self, raw: FloatArray | None, robot: RobotState, R_world_sensor: FloatArray
    ) -> None:
        if raw is None:  # missing, or not 6 finite values
            self._counters["force_missing"] += 1
            return
        try:
            if self._tare_requested:
                self.wrench.tare(raw, R_world_sensor)
                self._tare_requested = False
            wrench = self.wrench.process_at_pose(raw, R_world_sensor, robot.t)
        except ValueError as exc:
            self._counters["force_rejected"] += 1
            log.warning("%s: force sample rejected: %s", self._name, exc)
            return
        reaction_world = R_world_sensor @ wrench[:3]
        # F_e of the paper is the force the robot applies: minus the reaction it measures.
        self._force = self.R_task.T @ (-reaction_world)
        self._force_t = robot.t - robot.wrench_age


def _finite(wrench: FloatArray | None) -> FloatArray | None:
    """A float copy of a reading of 6 finite values; None for anything else."""
    if wrench is None:
        return None
    raw = np.array(wrench, dtype=float)
    # One sum for the check: a sum is finite when every term is (barring an overflow of terms
    # near 1e308, which is no force reading either); of floats, cheaper than numpy's reduction.
    return raw if raw.shape == (6,) and math.isfinite(sum(raw.tolist())) else None
