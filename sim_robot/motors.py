"""DC motors and gears of an IRB 2400 class arm (paper eq. 10–15), and the joint friction of eq. 1.

Per joint i, motor angle θ_m = r q (r >> 1). With the armature inductance neglected (electrical
time constant ~1 ms, below the servo's bandwidth) the motor obeys

    J_m θ̈_m + f_m θ̇_m + τ_i / r = K_a i_a,      i_a = (v − K_b θ̇_m) / R_a,

which, divided by r, is eq. 10. Seen from the joint, the drive delivers

    τ_drive = (r K_a / R_a) v − r² (f_m + K_a K_b / R_a) q̇ − r² J_m q̈,

so the rotor inertia enters the rigid-body model as `model.armature = r² J_m` (eq. 15) and the
rest is a voltage gain `b = r K_a / R_a` and a (large) viscous term `D_m = r² (f_m + K_a K_b/R_a)`.

Numbers are *plausible*, not ABB data (ABB publishes neither motor nor gear data for the
IRB 2400): axes 1–3 carry ~2 kW servo motors, axes 4–6 ~0.5 kW ones. The ratios follow from the
published axis speeds (150°/s for axes 1–3, 360°/s for axes 4–5, 450°/s for axis 6 on the
IRB 2400/16) and a motor top speed of 3000–3600 rpm (314–377 rad/s): r = ω_motor / ω_axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def _v(*x: float) -> F64:
    return np.array(x, dtype=np.float64)


@dataclass(frozen=True)
class DriveParams:
    # Gear ratio r: 314 rad/s / 2.618 rad/s ≈ 120 (axes 1–2), 110 on axis 3 (its motor sits
    # behind the elbow and turns a little slower), 377/6.28 = 60 (axes 4–5), 377/7.85 = 48.
    r: F64 = field(default_factory=lambda: _v(120.0, 120.0, 110.0, 60.0, 60.0, 48.0))
    # Rotor inertia J_m [kg m²]: 1.5e-3 for a ~2 kW servo motor with brake (catalogue range
    # 1–3e-3), 2.5e-4 for the 0.5 kW wrist motors. r² J_m = 21.6, 21.6, 18.2, 0.9, 0.9, 0.58.
    J_m: F64 = field(default_factory=lambda: _v(1.5e-3, 1.5e-3, 1.5e-3, 2.5e-4, 2.5e-4, 2.5e-4))
    # Motor viscous friction f_m [N m s/rad] (bearings, seal): ~0.1 % of rated torque per rad/s.
    f_m: F64 = field(default_factory=lambda: _v(1e-3, 1e-3, 1e-3, 2e-4, 2e-4, 2e-4))
    # Torque constant K_a [N m/A] = back-EMF constant K_b [V s/rad] in SI units.
    K_a: F64 = field(default_factory=lambda: _v(1.0, 1.0, 1.0, 0.5, 0.5, 0.5))
    # Armature resistance R_a [Ω]: ~1.2 Ω for the big motors, ~3 Ω for the small ones.
    R_a: F64 = field(default_factory=lambda: _v(1.2, 1.2, 1.2, 3.0, 3.0, 3.0))
    # Drive voltage limit [V]: a 560 V DC bus (400 V mains), minus headroom: 400 V. Back-EMF at
    # the axis speed limit is K_b r ω_max ≈ 314 V (axes 1–3) and 188 V (axes 4–6): fits.
    v_max: F64 = field(default_factory=lambda: _v(400.0, 400.0, 400.0, 400.0, 400.0, 400.0))
    # Joint-side friction (eq. 1, gearbox): viscous D [N m s/rad] and Coulomb τ_c [N m].
    # Harmonic/RV gearboxes lose a few % of rated torque: axis 1–3 ~1–3 % of ~1500 N m.
    D: F64 = field(default_factory=lambda: _v(40.0, 40.0, 30.0, 4.0, 4.0, 2.0))
    tau_c: F64 = field(default_factory=lambda: _v(30.0, 40.0, 25.0, 5.0, 5.0, 3.0))
    # Coulomb friction is regularised as τ_c tanh(q̇ / v_eps) [rad/s] and treated implicitly.
    v_eps: float = 1e-3

    @property
    def K_b(self) -> F64:  # noqa: N802 (the paper's symbol)
        return self.K_a

    @property
    def armature(self) -> F64:
        """r² J_m, the rotor inertia seen at the joint (eq. 15)."""
        return self.r**2 * self.J_m

    @property
    def gain(self) -> F64:
        """b = r K_a / R_a: joint torque per volt at standstill [N m/V] (eq. 14 × r²)."""
        return self.r * self.K_a / self.R_a

    @property
    def damping(self) -> F64:
        """Total linear joint damping D + r² (f_m + K_a K_b / R_a) [N m s/rad] (eq. 12, 15)."""
        return self.D + self.r**2 * (self.f_m + self.K_a * self.K_b / self.R_a)
