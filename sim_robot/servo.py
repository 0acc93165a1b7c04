"""The closed joint controller: a PID on motor voltage (paper eq. 18), gains fixed at the factory.

    v = −K_mp e_p − K_mi ∫ e_p dt − K_md ė_p,    e_p = q − q_sp,   ė_p = q̇ − q̇_sp

Tuning rule ("manufacturer" side, not adjustable from outside): with r >> 1 each joint is close
to eq. 20, J q̈ + D q̇ = b v with J = r² J_m + H_ii(q_nom), D the motors' damping and b = r K_a/R_a.
The closed loop J s³ + (D + b K_md) s² + b K_mp s + b K_mi is placed at (s + ω)³ with
ω = 150 rad/s (24 Hz, 1/7 of the 1 kHz servo rate), i.e.

    K_md = (3 ω J − D) / b,   K_mp = 3 ω² J / b,   K_mi = ω³ J / b.

The loop is type 2 (plant integrator + integral action): zero error for a constant set-point
(gravity is taken by the integral) and a small error, dominated by the ω⁻³ term, for smooth
time-varying set-points: Assumption 1. Anti-windup: the integral is frozen while the output
is saturated in the direction of the error.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.sim_robot.motors import DriveParams

F64 = NDArray[np.float64]

SERVO_BANDWIDTH = 150.0  # rad/s, the closed-loop triple pole
NOMINAL_Q = np.zeros(6)  # the pose the factory tuned at


def factory_gains(model: pin.Model, drive: DriveParams) -> tuple[F64, F64, F64]:
    """(K_mp, K_mi, K_md) from the tuning rule above."""
    data = model.createData()
    m = np.asarray(pin.crba(model, data, NOMINAL_Q))
    h = np.diag(m).copy() - np.asarray(model.armature)  # rigid-body part only
    j = drive.armature + h
    w = SERVO_BANDWIDTH
    b = drive.gain
    kd = np.maximum((3.0 * w * j - drive.damping) / b, 0.0)
    kp = 3.0 * w**2 * j / b
    ki = w**3 * j / b
    return kp, ki, kd


class JointServo:
    """Sealed PID. `update` runs once per servo tick; no clock inside."""

    def __init__(
        self, model: pin.Model, drive: DriveParams, dt: float, integ: F64 | None = None
    ) -> None:
        """`integ`: optional storage for ∫e (shared with `kernel.ControllerKernel`)."""
        self._kp, self._ki, self._kd = factory_gains(model, drive)
        self._vmax = drive.v_max.copy()
        self._vmin = float(self._vmax.min())
        self._nkp, self._nki, self._nkd = -self._kp, -self._ki, -self._kd
        self._tmp = np.zeros(6)
        self._dt = dt
        self._integ = np.zeros(6) if integ is None else integ
        self.volts = np.zeros(6)

    def reset(self) -> None:
        self._integ[:] = 0.0
        self.volts[:] = 0.0

    def update(self, q: F64, v: F64, q_sp: F64, v_sp: F64) -> F64:
        e = q - q_sp
        integ = e * self._dt
        integ += self._integ
        u = self._nkp * e
        u += np.multiply(self._nki, integ, out=self._tmp)
        de = np.subtract(v, v_sp, out=self._tmp)
        de *= self._nkd
        u += de
        if np.abs(u, out=self._tmp).max() > self._vmin:
            vmax = self._vmax
            sat = self._tmp > vmax
            # conditional integration: keep the old integral where the output saturates
            integ = np.where(sat & (np.sign(u) == -np.sign(e)), self._integ, integ)
            u = np.clip(u, -vmax, vmax)
        self._integ[:] = integ
        self.volts = u
        return u

    @property
    def gains(self) -> tuple[F64, F64, F64]:
        return self._kp, self._ki, self._kd

    @property
    def v_max(self) -> F64:
        return self._vmax

    @property
    def integral(self) -> F64:
        return self._integ.copy()
