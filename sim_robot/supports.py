"""What holds the object from below: the holder (a support face, or three pins for a ball) and
the floor. Penalty contacts with friction (contact_law.py) at the box's corners, the sphere's
lowest point, or the pins; static, so only the object's velocity counts. Each step returns the
force and the moment about the object's centre, or None when nothing touches (a cheap test).
"""

from __future__ import annotations

import itertools
import math

import pinocchio as pin

from forceplan.sim_robot.body import RigidBody
from forceplan.sim_robot.contact_law import LawParams, penalty
from forceplan.sim_robot.vec import (
    ZERO,
    Vec,
    add,
    as_mat,
    as_vec,
    column,
    cross,
    dot,
    mul,
    norm,
    scale,
    sub,
    tmul,
)

Wrench = tuple[Vec, Vec]
SIGNS = list(itertools.product((-1.0, 1.0), repeat=3))


class PlaneSupport:
    """A face with outward normal = the frame's z, limited to `half_size` (None: unbounded),
    under a box (its 8 corners) or a sphere (its lowest point)."""

    def __init__(
        self,
        frame: pin.SE3,
        law: LawParams,
        *,
        half: Vec | None = None,
        radius: float | None = None,
        half_size: tuple[float, float] | None = None,
    ) -> None:
        self.o = as_vec(frame.translation)
        self.rot = as_mat(frame.rotation)
        self.n = column(self.rot, 2)
        self.level = dot(self.n, self.o)
        self.half_size = half_size
        self.law = law
        self.corners = (
            []
            if half is None
            else [(s[0] * half[0], s[1] * half[1], s[2] * half[2]) for s in SIGNS]
        )
        self.half = half
        self.radius = radius or 0.0
        self.e = [[0.0, 0.0, 0.0] for _ in range(max(1, len(self.corners)))]
        self.touching = False
        self.normal_force = 0.0

    def step(self, body: RigidBody, dt: float) -> Wrench | None:
        nx, ny, nz = self.n
        cx, cy, cz = body.p
        gap = cx * nx + cy * ny + cz * nz - self.level  # the centre's height above the face
        if self.half is None:
            return self._sphere(body, gap - self.radius, dt)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = body.R
        b0, b1, b2 = (
            r00 * nx + r10 * ny + r20 * nz,
            r01 * nx + r11 * ny + r21 * nz,
            r02 * nx + r12 * ny + r22 * nz,
        )
        h = self.half
        if gap >= abs(b0) * h[0] + abs(b1) * h[1] + abs(b2) * h[2]:
            self._off()
            return None
        vx, vy, vz = body.v
        wx, wy, wz = body.w
        fx = fy = fz = tx = ty = tz = total = 0.0
        for i, (a, b, c) in enumerate(self.corners):  # inlined: this runs 4–8 times a step
            depth = -gap - (b0 * a + b1 * b + b2 * c)
            e = self.e[i]
            if depth <= 0.0:
                e[0] = e[1] = e[2] = 0.0
                continue
            ax, ay, az = (
                r00 * a + r01 * b + r02 * c,
                r10 * a + r11 * b + r12 * c,
                r20 * a + r21 * b + r22 * c,
            )
            if not self._inside((cx + ax, cy + ay, cz + az)):
                e[0] = e[1] = e[2] = 0.0
                continue
            v = (vx + wy * az - wz * ay, vy + wz * ax - wx * az, vz + wx * ay - wy * ax)
            (f0, f1, f2), fn, _ = penalty(self.law, depth, 1.0, self.n, v, e, dt)
            if fn > 0.0:
                total += fn
                fx, fy, fz = fx + f0, fy + f1, fz + f2
                tx, ty, tz = tx + ay * f2 - az * f1, ty + az * f0 - ax * f2, tz + ax * f1 - ay * f0
        self.normal_force = total
        self.touching = total > 0.0
        return ((fx, fy, fz), (tx, ty, tz)) if self.touching else None

    def _sphere(self, body: RigidBody, gap: float, dt: float) -> Wrench | None:
        if gap >= 0.0:
            self._off()
            return None
        arm = scale(self.n, -self.radius)
        v = add(body.v, cross(body.w, arm))
        f, fn, _ = penalty(self.law, -gap, 1.0, self.n, v, self.e[0], dt)
        self.normal_force = fn
        self.touching = fn > 0.0
        return (f, cross(arm, f)) if self.touching else None

    def _inside(self, pt: Vec) -> bool:
        if self.half_size is None:
            return True
        local = tmul(self.rot, sub(pt, self.o))
        return abs(local[0]) <= self.half_size[0] and abs(local[1]) <= self.half_size[1]

    def _off(self) -> None:
        if self.touching:
            self.touching = False
            self.normal_force = 0.0
            for e in self.e:
                e[0] = e[1] = e[2] = 0.0


class PinSupport:
    """Three pins at 120° on a circle in the frame's xy plane, under a sphere (a ball stand)."""

    def __init__(self, frame: pin.SE3, law: LawParams, pin_radius: float, radius: float) -> None:
        o, rot = as_vec(frame.translation), as_mat(frame.rotation)
        self.pins = [
            add(o, mul(rot, (pin_radius * math.cos(a), pin_radius * math.sin(a), 0.0)))
            for a in (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
        ]
        self.law = law
        self.radius = radius
        self.e = [[0.0, 0.0, 0.0] for _ in range(3)]
        self.touching = False
        self.normal_force = 0.0

    def step(self, body: RigidBody, dt: float) -> Wrench | None:
        centre = body.p
        force, torque, total = ZERO, ZERO, 0.0
        for i, q in enumerate(self.pins):
            rel = sub(centre, q)
            d = norm(rel)
            e = self.e[i]
            if d >= self.radius:
                e[0] = e[1] = e[2] = 0.0
                continue
            n = scale(rel, 1.0 / d)  # push the ball away from the pin
            f, fn, _ = penalty(self.law, self.radius - d, 1.0, n, body.point_velocity(q), e, dt)
            if fn > 0.0:
                total += fn
                force = add(force, f)
                torque = add(torque, cross(sub(q, centre), f))
        self.normal_force = total
        self.touching = total > 0.0
        return (force, torque) if self.touching else None
