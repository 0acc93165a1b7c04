"""The paper's force law in the position reference (eq. 22–24), per task axis.

    x_f = K_p e_F + K_i ∫ e_F dt,   e_F = F_d − F_e,   x_d = x_0 + R_task x_f

The task frame is (t1, t2, z) with z = −n pointing into the surface, so a positive F_e,z means
the robot presses, and a positive x_f,z moves the reference into the surface. Only the
force-controlled axes (the selection, P(x) for a rigid plane) are integrated; the others keep
x_f = 0, so the tangential integral cannot wind up (paper Prop. 1, case a).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class OuterLaw(Protocol):
    """What the phases of a surface task call at the outer rate: the PI law here, or a
    baseline (`baselines.py`). Vectors in the task frame; `correction` is x_f (m), added to
    the nominal reference: x_d = x_0 + R_task x_f."""

    @property
    def correction(self) -> FloatArray: ...

    def reset(self, correction: FloatArray | None = None, error: FloatArray | None = None) -> None:
        """Start again, with x_f = `correction` where the law can start there (bumpless)."""

    def update(
        self, error: FloatArray, dt: float, setpoint: FloatArray | None = None
    ) -> FloatArray:
        """One outer step: force error e_F = F_d − F_e and the setpoint F_d (N) over `dt` s."""


class AxisLaw(OuterLaw, Protocol):
    """An outer law whose force-controlled axes (`selection`, 1 or 0 per axis) can change
    between steps: a cooperative task's push law takes its stage's direction."""

    selection: FloatArray


class ForceLaw:
    """PI force law with a bound on |x_f| (anti-windup by back-calculation of the integral)."""

    def __init__(
        self,
        kp: FloatArray,
        ki: FloatArray,
        axes: FloatArray,
        max_correction: float,
    ) -> None:
        self.kp = np.asarray(kp, dtype=float)
        self.ki = np.asarray(ki, dtype=float)
        self.selection = np.asarray(axes, dtype=float)
        self.max_correction = max_correction
        self.integral = np.zeros(3)
        self.correction = np.zeros(3)
        self.saturated = False

    def reset(self, correction: FloatArray | None = None, error: FloatArray | None = None) -> None:
        """Start with x_f = `correction` (bumpless transfer): the integral absorbs what the
        proportional term does not explain."""
        target = np.zeros(3) if correction is None else np.asarray(correction, dtype=float)
        e = np.zeros(3) if error is None else np.asarray(error, dtype=float)
        target = self._clamp(self.selection * target)
        with np.errstate(divide="ignore", invalid="ignore"):
            integral = np.where(self.ki > 0.0, (target - self.kp * e) / self.ki, 0.0)
        self.integral = self.selection * integral
        self.correction = target
        self.saturated = False

    def retune(self, kp: float, ki: float, error: FloatArray) -> None:
        """New gains on the force-controlled axes, bumpless: x_f is kept, the integral takes
        what the new proportional term (with `error`, N) does not explain."""
        axes = self.selection > 0.0
        self.kp = np.where(axes, kp, self.kp)
        self.ki = np.where(axes, ki, self.ki)
        self.reset(self.correction, error)

    def update(
        self, error: FloatArray, dt: float, setpoint: FloatArray | None = None
    ) -> FloatArray:
        """One outer step with force error `error` (N, task frame) over `dt` seconds (the PI
        law needs no `setpoint`)."""
        # In floats, element by element in numpy's order (the same bits): for 3-vectors at
        # every outer step, cheaper than seven ufunc calls.
        s0, s1, s2 = self.selection.tolist()
        r0, r1, r2 = np.asarray(error, dtype=float).tolist()
        e0, e1, e2 = s0 * r0, s1 * r1, s2 * r2
        i0, i1, i2 = self.integral.tolist()
        i0, i1, i2 = i0 + e0 * dt, i1 + e1 * dt, i2 + e2 * dt
        (p0, p1, p2), (k0, k1, k2) = self.kp.tolist(), self.ki.tolist()
        correction = np.array((p0 * e0 + k0 * i0, p1 * e1 + k1 * i1, p2 * e2 + k2 * i2))
        clamped = self._clamp(correction)
        self.saturated = clamped is not correction
        if self.saturated:
            # Back-calculate: keep the integral at the value that produces the bound.
            e = np.array((e0, e1, e2))
            with np.errstate(divide="ignore", invalid="ignore"):
                integral = np.where(self.ki > 0.0, (clamped - self.kp * e) / self.ki, 0.0)
            self.integral = self.selection * integral
        else:
            self.integral = np.array((s0 * i0, s1 * i1, s2 * i2))
        self.correction = clamped
        return clamped.copy()

    def _clamp(self, correction: FloatArray) -> FloatArray:
        """`correction` itself when within the bound, else a scaled copy."""
        norm = math.sqrt(float(correction @ correction))
        if norm <= self.max_correction:
            return correction
        return correction * (self.max_correction / norm)
