"""A free rigid body (the grasped object) in the cell frame.

State: centre p, rotation R (body → world), linear velocity v, angular velocity w, all world
axes, as floats (sim_robot/vec.py says why). Semi-implicit Euler at the physics rate, like the
arms: velocities first from this step's forces, then the pose from the new velocities; the
rotation advances by the exponential map in body axes, so it stays a rotation (re-orthonormalised
now and then against rounding). Euler's equations in body axes, gyroscopic term explicit (fine
for the slow turns of a held part).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from forceplan.sim_robot.vec import Mat, Vec, add, as_mat, as_vec, cross, exp_so3, matmul, mul, tmul

F64 = NDArray[np.float64]
G_Z = -9.81


class RigidBody:
    _RENORM = 1000  # steps between re-orthonormalisations

    def __init__(self, mass: float, inertia: F64, position: F64, rotation: F64) -> None:
        self.mass = mass
        self.inertia = as_vec(inertia)  # principal, body axes
        self._inv_m = 1.0 / mass
        self._inv_i = as_vec([1.0 / c for c in self.inertia])
        self.p: Vec = as_vec(position)
        self.R: Mat = as_mat(np.asarray(rotation, dtype=np.float64))
        self.v: Vec = (0.0, 0.0, 0.0)
        self.w: Vec = (0.0, 0.0, 0.0)
        self._n = 0

    def point_velocity(self, point: Vec) -> Vec:
        """Velocity of the body's material point at `point` (world)."""
        return add(
            self.v,
            cross(self.w, (point[0] - self.p[0], point[1] - self.p[1], point[2] - self.p[2])),
        )

    def step(self, force: Vec, torque: Vec, dt: float) -> None:
        """Advance dt under gravity + `force` (world, at the centre) + `torque` (world)."""
        im = self._inv_m * dt
        vx, vy, vz = self.v
        self.v = (vx + force[0] * im, vy + force[1] * im, vz + (force[2] * self._inv_m + G_Z) * dt)
        r = self.R
        wb = tmul(r, self.w)
        i, ii = self.inertia, self._inv_i
        gyro = cross(wb, (i[0] * wb[0], i[1] * wb[1], i[2] * wb[2]))
        tb = tmul(r, torque)
        wb = (
            wb[0] + (tb[0] - gyro[0]) * ii[0] * dt,
            wb[1] + (tb[1] - gyro[1]) * ii[1] * dt,
            wb[2] + (tb[2] - gyro[2]) * ii[2] * dt,
        )
        self.w = mul(r, wb)
        px, py, pz = self.p
        vx, vy, vz = self.v
        self.p = (px + vx * dt, py + vy * dt, pz + vz * dt)
        self.R = matmul(r, exp_so3((wb[0] * dt, wb[1] * dt, wb[2] * dt)))
        self._n += 1
        if self._n % self._RENORM == 0:
            u, _, vt = np.linalg.svd(np.array(self.R))
            self.R = as_mat(u @ vt)

    @property
    def rotation(self) -> F64:
        return np.array(self.R)

    @property
    def position(self) -> F64:
        return np.array(self.p)

    @property
    def quaternion(self) -> F64:
        """[w, x, y, z]."""
        import pinocchio as pin

        q = pin.Quaternion(self.rotation)
        q.normalize()
        return np.array([q.w, q.x, q.y, q.z])
