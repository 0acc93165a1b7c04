"""The closed controller's per-tick arithmetic as ONE affine map (a performance path).

In steady operation (session running after ramp-in, or holding) and away from every clamp
(speed limit, joint limit, voltage limit) the EGM motion layer (`motion.py`) and the PID
(`servo.py`) are linear per joint. Their state and inputs are stacked in X (9 × 6 rows:
q_ref, q̇_ref, q_sp, ∫e, q_target, q̇_target, q, q̇, 1) and one matrix product gives
Y = [q_ref⁺, q̇_ref⁺, q_sp⁺, ∫e⁺, q̇_sp, v, and the three clamped quantities normalised by
their bounds]. If any normalised value exceeds 1 the result is discarded and the exact
per-module code runs instead, so both paths give the same numbers
(`tests/unit/test_sim_kernel.py`). This replaces ~25 numpy calls on 6-vectors by ~6: Python's
per-call overhead, not arithmetic, is what a servo tick costs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

# rows of X
Q_REF, V_REF, Q_SP, INTEG, Q_TGT, V_TGT, Q, V, ONE = range(9)
NX = 9
NY = 9  # q_ref, v_ref, q_sp, integ, v_sp, u, |speed|/vmax, |q_sp - mid|/half, |u|/umax


def _row(*pairs: tuple[int, float | F64]) -> F64:
    r = np.zeros((NX, 6))
    for i, c in pairs:
        r[i] += c
    return r


def build_map(
    *,
    alpha: float,
    k: float,
    dt: float,
    kp: F64,
    ki: F64,
    kd: F64,
    vmax: F64,
    lower: F64,
    upper: F64,
    umax: F64,
    running: bool,
) -> F64:
    """The (NY·6 × NX·6) matrix of one tick; coefficient rows composed like the equations."""
    one = np.ones(6)
    if running:
        q_ref = _row((Q_REF, 1.0 - alpha), (Q_TGT, alpha))
        v_ref = _row((V_REF, 1.0 - alpha), (V_TGT, alpha))
        speed = k * (q_ref - _row((Q, one))) + v_ref
    else:  # holding: the motion layer is frozen, the PID tracks a constant set-point
        q_ref = _row((Q_REF, one))
        v_ref = _row((V_REF, one))
        speed = np.zeros((NX, 6))
    q_sp = _row((Q_SP, one)) + dt * speed
    e = _row((Q, one)) - q_sp
    integ = _row((INTEG, one)) + dt * e
    u = -kp * e - ki * integ - kd * (_row((V, one)) - speed)
    mid, half = (upper + lower) / 2.0, (upper - lower) / 2.0
    rows = [
        q_ref,
        v_ref,
        q_sp,
        integ,
        speed,
        u,
        speed / vmax,
        (q_sp - _row((ONE, mid))) / half,
        u / umax,
    ]
    m = np.zeros((NY * 6, NX * 6))
    for a, r in enumerate(rows):
        for j in range(6):
            m[a * 6 + j, j::6] = r[:, j]
    return m


class ControllerKernel:
    """Owns the stacked state X; the motion layer and the servo hold views into it."""

    def __init__(self) -> None:
        self.x = np.zeros((NX, 6))
        self.x[ONE] = 1.0
        self._xf = self.x.reshape(-1)
        self._y: F64 = np.zeros((NY, 6))
        self._u: F64 = self._y[5]
        self._yf = self._y.reshape(-1)
        self._abs = np.zeros((3, 6))
        self.maps: dict[bool, F64] = {}
        self.fast_ticks = 0
        self.slow_ticks = 0

    def step(self, running: bool, q: F64, v: F64, v_sp: F64) -> F64 | None:
        """One tick; the voltages, or None (nothing written) if a clamp would act."""
        x = self.x
        x[Q] = q
        x[V] = v
        np.matmul(self.maps[running], self._xf, out=self._yf)
        y = self._y
        if np.abs(y[6:9], out=self._abs).max() > 1.0:
            self.slow_ticks += 1
            return None
        x[:4] = y[:4]
        v_sp[:] = y[4]
        self.fast_ticks += 1
        return self._u
