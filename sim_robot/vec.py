"""3-vectors and 3×3 matrices as tuples of floats, for the object physics' per-step kernels.

Why not numpy here: on (n, 3) arrays every numpy call costs ~1–2 µs of Python overhead whatever
the size, so a contact law of ~30 calls costs ~35 µs per step even when vectorised over all
contacts; the same law on floats costs ~2 µs per contact (bench/bench_sim_two_arms.py prints the
step's cost). Matrices are row tuples; `R` maps body axes to world axes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Vec = tuple[float, float, float]
Mat = tuple[Vec, Vec, Vec]
ZERO: Vec = (0.0, 0.0, 0.0)


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec, s: float) -> Vec:
    return (a[0] * s, a[1] * s, a[2] * s)


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def mul(r: Mat, a: Vec) -> Vec:
    """R a."""
    r0, r1, r2 = r
    return (dot(r0, a), dot(r1, a), dot(r2, a))


def tmul(r: Mat, a: Vec) -> Vec:
    """Rᵀ a."""
    r0, r1, r2 = r
    x, y, z = a
    return (
        r0[0] * x + r1[0] * y + r2[0] * z,
        r0[1] * x + r1[1] * y + r2[1] * z,
        r0[2] * x + r1[2] * y + r2[2] * z,
    )


def column(r: Mat, k: int) -> Vec:
    return (r[0][k], r[1][k], r[2][k])


def matmul(a: Mat, b: Mat) -> Mat:
    b0, b1, b2 = column(b, 0), column(b, 1), column(b, 2)
    a0, a1, a2 = a
    return (
        (dot(a0, b0), dot(a0, b1), dot(a0, b2)),
        (dot(a1, b0), dot(a1, b1), dot(a1, b2)),
        (dot(a2, b0), dot(a2, b1), dot(a2, b2)),
    )


def exp_so3(w: Vec) -> Mat:
    """Rotation by the vector w (Rodrigues)."""
    th = norm(w)
    if th < 1e-12:
        return ((1.0, -w[2], w[1]), (w[2], 1.0, -w[0]), (-w[1], w[0], 1.0))
    x, y, z = w[0] / th, w[1] / th, w[2] / th
    s, c = math.sin(th), math.cos(th)
    t = 1.0 - c
    return (
        (c + x * x * t, x * y * t - z * s, x * z * t + y * s),
        (y * x * t + z * s, c + y * y * t, y * z * t - x * s),
        (z * x * t - y * s, z * y * t + x * s, c + z * z * t),
    )


def as_vec(a: NDArray[np.float64] | tuple[float, ...] | list[float]) -> Vec:
    x, y, z = (float(c) for c in a)
    return (x, y, z)


def as_mat(r: NDArray[np.float64]) -> Mat:
    rows = r.tolist()
    return (as_vec(rows[0]), as_vec(rows[1]), as_vec(rows[2]))
