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

from forceplan.sim_robot.vec import Mat, Vec, add, as_mat, as_vec, cross, exp_so3, matmul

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
        vx, vy, vz = vx + force[0] * im, vy + force[1] * im, vz + force[2] * im + G_Z * dt
        self.v = (vx, vy, vz)
        r = self.R
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
        x, y, z = self.w
        wb0, wb1, wb2 = (
            r00 * x + r10 * y + r20 * z,
            r01 * x + r11 * y + r21 * z,
            r02 * x + r12 * y + r22 * z,
        )
        x, y, z = torque
        t0, t1, t2 = (
            r00 * x + r10 * y + r20 * z,
            r01 * x + r11 * y + r21 * z,
            r02 * x + r12 * y + r22 * z,
        )
        (i0, i1, i2), (j0, j1, j2) = self.inertia, self._inv_i
        # Euler: I ẇ = τ − w × (I w), in body axes
        wb0 += (t0 - (wb1 * i2 * wb2 - wb2 * i1 * wb1)) * j0 * dt
        wb1 += (t1 - (wb2 * i0 * wb0 - wb0 * i2 * wb2)) * j1 * dt
        wb2 += (t2 - (wb0 * i1 * wb1 - wb1 * i0 * wb0)) * j2 * dt
        self.w = (
            r00 * wb0 + r01 * wb1 + r02 * wb2,
            r10 * wb0 + r11 * wb1 + r12 * wb2,
            r20 * wb0 + r21 * wb1 + r22 * wb2,
        )
        px, py, pz = self.p
        self.p = (px + vx * dt, py + vy * dt, pz + vz * dt)
        if wb0 or wb1 or wb2:
            self.R = matmul(r, exp_so3((wb0 * dt, wb1 * dt, wb2 * dt)))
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
