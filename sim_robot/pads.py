"""Flat circular pads (one per arm) on the object: a contact patch, not a point.

Each pad is a disc of radius r at the TCP, its normal N the tool z (out of the face). Per pad:

- normal force from the pad's compliance (contact_law.py), scaled by the fraction of the disc
  that lies on the face (so a part sliding out of the pads loses its grip smoothly);
- tangential force: regularised Coulomb with the pad's shear stiffness, capped at μ F_n;
- moment about the normal: the twist of the shear layer, k_φ = k_t r²/2, capped by friction at
  μ F_n · 2r/3 (a uniformly pressed disc);
- box only, moments about the tangential axes: a face tilted against the pad presses one side
  harder, M = −(k_n r²/4) (m_⊥ × m) − (c_n r²/4) ω_t (m the face normal, m_⊥ its part in the
  pad plane), capped at F_n r (the centre of pressure cannot leave the disc).

So every moment the grasp can resist scales with the grasp force: a weak grasp lets the part
slip, turn in the pads or fall. Sphere: the ball's pressure stiffness in series with the pad,
the patch radius a = sqrt(D δ_ball) for the twist, and no tilt moment (it rolls).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from forceplan.sim_robot.body import RigidBody
from forceplan.sim_robot.contact_law import LawParams, penalty, twist
from forceplan.sim_robot.vec import ZERO, Vec, add, column, cross, dot, norm, scale, sub, tmul
from forceplan.sim_robot.world_config import BallPhysics, PadConfig

EDGE_M = 0.003  # m: a ball's contact fades out over the pad's last 3 mm
PadFrame = tuple[Vec, Vec, Vec, Vec]  # centre, face normal, velocity, angular velocity (world)


@dataclass
class PadWrench:
    """Per pad, world frame: force on the pad, moment on it about its centre, normal force."""

    force: list[Vec]
    moment: list[Vec]
    normal_force: list[float]
    active: list[bool]

    @property
    def touching(self) -> int:
        return sum(self.active)


class PadContacts:
    """The pads' contact state with one object (a box of half-extents `half`, or a ball)."""

    def __init__(
        self,
        cfg: PadConfig,
        n_pads: int,
        *,
        half: Vec | None = None,
        radius: float | None = None,
        ball: BallPhysics | None = None,
    ) -> None:
        self.cfg = cfg
        self.r = cfg.radius
        self.half = half
        self.radius = radius or 0.0
        k_n, c_n = cfg.stiffness, cfg.damping
        self.k_ball = 0.0
        if half is None:
            assert radius is not None and ball is not None
            self.k_ball = ball.pressure_pa * math.pi * 2.0 * radius  # F ≈ p π D δ
            k_n = series(cfg.stiffness, self.k_ball)
            c_n = series(cfg.damping, ball.damping)
        self.law = LawParams(k_n, c_n, cfg.shear_stiffness, cfg.shear_damping, cfg.friction_mu)
        reach = (norm(half) if half is not None else self.radius) + self.r
        self._reach2 = reach * reach
        self.e = [[0.0, 0.0, 0.0] for _ in range(n_pads)]  # shear stretch per pad
        self.phi = [0.0] * n_pads  # twist stretch
        self.active = [False] * n_pads
        self.slip_b: list[Vec] = [ZERO] * n_pads  # sliding since the contact began (object axes)
        self.twist = [0.0] * n_pads  # rad turned in the pad since the contact began
        self.n = n_pads

    def step(self, frames: list[PadFrame], body: RigidBody, dt: float) -> PadWrench | None:
        out: PadWrench | None = None
        c = body.p
        for i, frame in enumerate(frames):
            rel = sub(frame[0], c)
            if dot(rel, rel) > self._reach2:
                self._open(i)
                continue
            got = self._pad(i, frame, body, rel, dt)
            if got is None:
                self._open(i)
                continue
            if out is None:
                zeros = [ZERO] * self.n
                out = PadWrench(list(zeros), list(zeros), [0.0] * self.n, [False] * self.n)
            out.force[i], out.moment[i], out.normal_force[i] = got
            out.active[i] = True
        return out

    def _open(self, i: int) -> None:
        if self.active[i]:
            self.active[i] = False
            self.e[i] = [0.0, 0.0, 0.0]
            self.phi[i] = 0.0

    def _pad(
        self, i: int, frame: PadFrame, body: RigidBody, rel: Vec, dt: float
    ) -> tuple[Vec, Vec, float] | None:
        p, n, v, w = frame
        geo = self._box(p, n, body, rel) if self.half is not None else self._sphere(p, n, body)
        if geo is None:
            return None
        depth, frac, normal, q = geo
        arm = sub(q, p)
        v_rel = sub(add(v, cross(w, arm)), body.point_velocity(q))
        f, fn, slide = penalty(self.law, depth, frac, normal, v_rel, self.e[i], dt)
        if fn <= 0.0:
            return None
        if not self.active[i]:  # a new contact: its slip counts from here
            self.active[i] = True
            self.slip_b[i] = ZERO
            self.twist[i] = 0.0
        elif slide is not ZERO:
            self.slip_b[i] = add(self.slip_b[i], tmul(body.R, slide))
        w_rel = sub(w, body.w)
        m_n = self._twist(i, fn, frac, dot(w_rel, n), dt)
        moment = add(cross(arm, f), scale(n, m_n))
        if self.half is not None:
            moment = add(moment, self._tilt(n, normal, w_rel, fn, frac))
        return f, moment, fn

    def _box(
        self, p: Vec, n: Vec, body: RigidBody, rel: Vec
    ) -> tuple[float, float, Vec, Vec] | None:
        """The face facing the pad: depth of the pad's centre into it, the disc's fraction on it,
        the face's normal (world, out of the part: the push on the pad). Point: the centre."""
        half = self.half
        assert half is not None
        pb = tmul(body.R, rel)
        nb = tmul(body.R, n)
        a0, a1, a2 = abs(nb[0]), abs(nb[1]), abs(nb[2])
        k = 0 if a0 >= a1 and a0 >= a2 else (1 if a1 >= a2 else 2)
        s = -1.0 if nb[k] > 0.0 else 1.0
        depth = half[k] - s * pb[k]
        if depth <= 0.0 or depth >= half[k]:
            return None
        r, r2 = self.r, 2.0 * self.r
        frac = 1.0
        for j in (0, 1, 2):
            if j != k:
                frac *= min(1.0, max(0.0, (half[j] - abs(pb[j]) + r) / r2))
        if frac <= 0.0:
            return None
        return depth, frac, scale(column(body.R, k), s), p

    def _sphere(self, p: Vec, n: Vec, body: RigidBody) -> tuple[float, float, Vec, Vec] | None:
        d = dot(sub(body.p, p), n)  # the centre's height above the pad plane
        depth = self.radius - d
        if depth <= 0.0 or d <= 0.0:
            return None
        q = sub(body.p, scale(n, d))  # the patch centre, on the pad plane
        frac = min(1.0, max(0.0, (self.r + EDGE_M - norm(sub(q, p))) / (2.0 * EDGE_M)))
        if frac <= 0.0:
            return None
        return depth, frac, scale(n, -1.0), q

    def _twist(self, i: int, fn: float, frac: float, w_rel: float, dt: float) -> float:
        """Moment about the pad's normal (on the pad)."""
        cfg = self.cfg
        if self.half is not None:
            a2 = self.r * self.r
        else:  # the ball's patch: area π D δ_ball = π a²
            a2 = min(2.0 * self.radius * fn / self.k_ball, self.r * self.r)
        k = frac * cfg.shear_stiffness * a2 / 2.0
        c = frac * cfg.shear_damping * a2 / 2.0
        cap = cfg.friction_mu * fn * (2.0 / 3.0) * math.sqrt(a2)
        m, slip = twist(k, c, cap, w_rel, self.phi, i, dt)
        self.twist[i] += slip
        return m

    def _tilt(self, n: Vec, normal: Vec, w_rel: Vec, fn: float, frac: float) -> Vec:
        """A face tilted against the pad: the pressure gradient's moment (on the pad)."""
        m_perp = sub(normal, scale(n, dot(normal, n)))
        w_t = sub(w_rel, scale(n, dot(w_rel, n)))
        r2 = self.r * self.r / 4.0  # ∫ u uᵀ dA / A over a disc
        moment = add(
            scale(cross(m_perp, normal), -frac * self.cfg.stiffness * r2),
            scale(w_t, -frac * self.cfg.damping * r2),
        )
        mag, cap = norm(moment), fn * self.r
        return scale(moment, cap / mag) if mag > cap else moment

    def slip(self, i: int) -> float:
        """|sliding| of pad i since its contact began [m]."""
        return norm(self.slip_b[i])


def series(a: float, b: float) -> float:
    return 0.0 if a <= 0.0 or b <= 0.0 else 1.0 / (1.0 / a + 1.0 / b)
