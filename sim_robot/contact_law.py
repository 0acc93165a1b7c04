"""The contact law every object contact uses (pads, holder, pins, floor), one contact at a time.

Normal: Kelvin–Voigt penalty F_n = max(0, k δ + c δ̇), scaled by the contact's area fraction.
Tangential: regularised Coulomb friction with an elastic regularisation: a tangential spring
(the rubber's or the surface's shear stiffness) stretched by the relative sliding velocity,
F_t = −k_t e − c_t v_t, capped at μ F_n. While the cap holds the surfaces stick and the
stretch stays elastic (a held part does not creep, as a velocity-regularised law would make it);
beyond it they slide, the stretch is reset to the cap, and the difference is the slip. A rolling
ball does not stretch the spring: only the velocity of the touching material points counts.
Moment about the normal: the same law on the twist (`twist`).

Floats, not numpy: see sim_robot/vec.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from forceplan.sim_robot.vec import ZERO, Vec


@dataclass(frozen=True)
class LawParams:
    k_n: float  # N/m
    c_n: float  # N s/m
    k_t: float  # N/m
    c_t: float  # N s/m
    mu: float


def penalty(
    p: LawParams, depth: float, frac: float, n: Vec, v: Vec, e: list[float], dt: float
) -> tuple[Vec, float, Vec]:
    """(force on the first body, normal force, its slide over the second this step).

    `n`: unit, the direction the normal force pushes the first body; `v`: velocity of the first
    body's touching point minus the second's; `e`: the tangential stretch, updated in place
    (zeroed when the contact opens)."""
    nx, ny, nz = n
    vx, vy, vz = v
    vn = vx * nx + vy * ny + vz * nz
    fn = frac * (p.k_n * depth - p.c_n * vn)  # δ̇ = −v · n
    if depth <= 0.0 or fn <= 0.0:
        e[0] = e[1] = e[2] = 0.0
        return ZERO, 0.0, ZERO
    tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
    ex, ey, ez = e
    en = ex * nx + ey * ny + ez * nz  # keep the stretch in the tangent plane
    ex += tx * dt - en * nx
    ey += ty * dt - en * ny
    ez += tz * dt - en * nz
    kt, ct = frac * p.k_t, frac * p.c_t
    fx, fy, fz = -kt * ex - ct * tx, -kt * ey - ct * ty, -kt * ez - ct * tz
    cap = p.mu * fn
    m2 = fx * fx + fy * fy + fz * fz
    slide = ZERO
    if m2 > cap * cap:
        s = cap / math.sqrt(m2)
        fx, fy, fz = fx * s, fy * s, fz * s
        sx, sy, sz = -fx / kt, -fy / kt, -fz / kt
        slide = (ex - sx, ey - sy, ez - sz)
        ex, ey, ez = sx, sy, sz
    e[0], e[1], e[2] = ex, ey, ez
    return (fn * nx + fx, fn * ny + fy, fn * nz + fz), fn, slide


def twist(
    k: float, c: float, cap: float, w_rel: float, phi: list[float], i: int, dt: float
) -> tuple[float, float]:
    """Friction-limited moment about the normal on the first body, −k φ − c ω capped at
    μ F_n ρ; `phi[i]` (the twist stretch) is updated in place. Returns (moment, twist slip)."""
    ph = phi[i] + w_rel * dt
    m = -k * ph - c * w_rel
    if abs(m) <= cap:
        phi[i] = ph
        return m, 0.0
    m = math.copysign(cap, m)
    new = -m / k if k > 0.0 else 0.0
    phi[i] = new
    return m, ph - new
