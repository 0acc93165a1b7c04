"""A small damped-least-squares IK for pose targets (the robot solves its own IK in pose mode)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

F64 = NDArray[np.float64]


class DlsIk:
    def __init__(self, model: pin.Model, frame: str, max_iter: int, tol: float) -> None:
        self.model = model
        self.data = model.createData()
        self.fid = model.getFrameId(frame)
        self.max_iter = max_iter
        self.tol = tol
        self.damping = 1e-4
        self.lower = model.lowerPositionLimit
        self.upper = model.upperPositionLimit

    def solve(self, target: pin.SE3, q0: F64) -> tuple[F64, bool]:
        """Joint vector reaching `target` (base frame), starting from q0; (q, converged)."""
        q = q0.copy()
        lam = self.damping
        for _ in range(self.max_iter):
            pin.forwardKinematics(self.model, self.data, q)
            cur = pin.updateFramePlacement(self.model, self.data, self.fid)
            err = pin.log6(cur.actInv(target)).vector  # in the local frame
            if np.linalg.norm(err[:3]) < self.tol and np.linalg.norm(err[3:]) < 10 * self.tol:
                return q, True
            jac = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam * np.eye(6), err)
            n = float(np.linalg.norm(dq))
            if n > 0.5:
                dq *= 0.5 / n
            q = q + dq
        return q, False

    def joint_speeds(self, q: F64, twist_world: F64) -> F64:
        """q̇ for a TCP twist (linear at the TCP, angular; base-frame axes)."""
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL_WORLD_ALIGNED)
        out: F64 = jac.T @ np.linalg.solve(jac @ jac.T + self.damping * np.eye(6), twist_world)
        return out
