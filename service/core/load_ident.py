"""Load identification: the tool's mass, centre of mass and the F/T sensor's bias from static
readings in a few orientations (what ABB calls load identification). Pure numpy, no I/O.

Model (the sign convention of :mod:`forceplan.service.core.wrench`): at rest in free space the
sensor reads, in its own frame,

    f = m g_s + b_f,    τ = c × (m g_s) + b_τ = −[g_s]× (m c) + b_τ,    g_s = R_world_sensorᵀ g

with ``g = (0, 0, −9.81)`` m/s² in the world. It is linear in ``θ = (m, m c, b_f, b_τ)``, and
splits in two: the forces give ``(m, b_f)``, the torques ``(m c, b_τ)``. Both are solved by
linear least squares; ``c = (m c) / m``.

Excitation: ``m`` is told apart from ``b_f`` only if ``g_s`` changes between the poses, and
``m c`` from ``b_τ`` only if the changes of ``g_s`` span at least two directions (a rotation
about gravity alone, or two orientations, leave one component of ``c`` unseen). The fit
refuses (:class:`LoadIdentError`) when either block is rank deficient or its condition number,
with every column scaled to unit norm, exceeds ``max_condition``.
:func:`propose_orientations` gives a well-conditioned set around a pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from forceplan.service.core.wrench import ROTATION_TOL, ToolLoad

__all__ = [
    "GRAVITY",
    "LoadFit",
    "LoadIdentError",
    "excitation",
    "fit_load",
    "propose_orientations",
]

FloatArray = NDArray[np.float64]

GRAVITY = (0.0, 0.0, -9.81)  # m/s², world frame
MAX_CONDITION = 100.0  # default refusal threshold (column-scaled condition number)


class LoadIdentError(ValueError):
    """The poses or readings cannot identify the load; the message says what is missing."""


@dataclass(frozen=True, eq=False)
class LoadFit:
    """The identified load. ``com`` in the sensor frame (m), ``bias`` ``[fx..nz]`` (N, N·m),
    the residual RMS per component, the fit's condition number, the readings used."""

    mass: float
    com: FloatArray
    bias: FloatArray
    residual_force_rms: float
    residual_torque_rms: float
    condition: float
    samples: int

    @property
    def tool(self) -> ToolLoad:
        """As the wrench processor takes it."""
        return ToolLoad(self.mass, self.com)


def _skew_rows(g: FloatArray) -> FloatArray:
    """(N, 3, 3) matrices −[g_i]× (so that −[g]× v = v × g)."""
    z = np.zeros(len(g))
    x, y, w = g[:, 0], g[:, 1], g[:, 2]
    return -np.stack([np.stack([z, -w, y], 1), np.stack([w, z, -x], 1), np.stack([-y, x, z], 1)], 1)


def _designs(g_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Force block (3N, 4): [g_s, I]; torque block (3N, 6): [−[g_s]×, I]."""
    n = len(g_s)
    eye = np.tile(np.eye(3), (n, 1))
    a_f = np.hstack([g_s.reshape(-1, 1), eye])
    a_t = np.hstack([_skew_rows(g_s).reshape(-1, 3), eye])
    return a_f, a_t


def _condition(a: FloatArray) -> float:
    norms = np.linalg.norm(a, axis=0)
    if (norms == 0.0).any():
        return math.inf
    s = np.linalg.svd(a / norms, compute_uv=False)
    return math.inf if s[-1] <= s[0] * 1e-12 else float(s[0] / s[-1])


def _rotations(value: ArrayLike) -> FloatArray:
    r = np.asarray(value, dtype=np.float64)
    if r.ndim != 3 or r.shape[1:] != (3, 3):
        raise ValueError(f"rotations must have shape (N, 3, 3), got {r.shape}")
    if not np.isfinite(r).all():
        raise ValueError("rotations have non-finite values")
    err = np.abs(np.einsum("nji,njk->nik", r, r) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > ROTATION_TOL) | (np.linalg.det(r) <= 0.0))
    if len(bad):
        raise ValueError(f"rotations {bad.tolist()} are not rotation matrices")
    return r


def _gravity_in_sensor(rotations: FloatArray, gravity: ArrayLike) -> FloatArray:
    g = np.asarray(gravity, dtype=np.float64)
    if g.shape != (3,) or not np.isfinite(g).all() or not np.linalg.norm(g) > 0.0:
        raise ValueError(f"gravity must be a finite non-zero 3-vector, got {gravity!r}")
    out: FloatArray = np.einsum("nji,j->ni", rotations, g)  # R_world_sensorᵀ g per pose
    return out


def excitation(rotations: ArrayLike, gravity: ArrayLike = GRAVITY) -> float:
    """The fit's condition number for these sensor orientations (inf: rank deficient)."""
    a_f, a_t = _designs(_gravity_in_sensor(_rotations(rotations), gravity))
    return max(_condition(a_f), _condition(a_t))


def fit_load(
    rotations: ArrayLike,
    wrenches: ArrayLike,
    *,
    gravity: ArrayLike = GRAVITY,
    max_condition: float = MAX_CONDITION,
    min_mass: float = 0.01,
) -> LoadFit:
    """Fit mass, centre of mass and bias from N static readings.

    ``rotations``: (N, 3, 3) ``R_world_sensor`` per reading; ``wrenches``: (N, 6) readings in
    the sensor frame (environment on tool, N and N·m), taken at rest out of contact.

    Raises:
        ValueError: malformed input (shapes, non-finite values, not rotations).
        LoadIdentError: the poses do not excite every parameter, or no load was seen.
    """
    r = _rotations(rotations)
    w = np.asarray(wrenches, dtype=np.float64)
    if w.shape != (len(r), 6) or not np.isfinite(w).all():
        raise ValueError(f"wrenches must be finite with shape ({len(r)}, 6), got {w.shape}")
    g_s = _gravity_in_sensor(r, gravity)
    a_f, a_t = _designs(g_s)
    cond = max(_condition(a_f), _condition(a_t))
    if not cond <= max_condition:
        raise LoadIdentError(_why(g_s, cond, max_condition))
    y_f, y_t = w[:, :3].reshape(-1), w[:, 3:].reshape(-1)
    th_f = np.linalg.lstsq(a_f, y_f, rcond=None)[0]
    th_t = np.linalg.lstsq(a_t, y_t, rcond=None)[0]
    mass = float(th_f[0])
    if mass < min_mass:
        raise LoadIdentError(
            f"identified mass {mass:.4f} kg is below {min_mass} kg: no tool to identify"
            " (or the sensor's sign convention is not environment-on-tool)"
        )
    return LoadFit(
        mass=mass,
        com=np.asarray(th_t[:3] / mass, dtype=np.float64),
        bias=np.concatenate([th_f[1:], th_t[3:]]),
        residual_force_rms=float(np.sqrt(np.mean((a_f @ th_f - y_f) ** 2))),
        residual_torque_rms=float(np.sqrt(np.mean((a_t @ th_t - y_t) ** 2))),
        condition=cond,
        samples=len(r),
    )


def _why(g_s: FloatArray, cond: float, limit: float) -> str:
    """Name what the poses lack: gravity directions in the sensor frame too alike."""
    spread = g_s - g_s.mean(axis=0)
    s = np.linalg.svd(spread, compute_uv=False) if len(g_s) > 1 else np.zeros(1)
    dims = int((s > 1e-6 * np.linalg.norm(g_s[0])).sum())
    seen = (
        f"gravity seen by the sensor varies in {dims} of the 2 directions needed"
        if dims < 2
        else "gravity seen by the sensor changes too little between the poses"
    )
    need = "tilt the tool further, about two different horizontal axes (3+ orientations)"
    return (
        f"the poses do not excite all load parameters (condition {cond:.3g} > {limit:g}):"
        f" {seen}; {need}"
    )


def _axis_angle(axis: FloatArray, angle: float) -> FloatArray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    out: FloatArray = np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)
    return out


def propose_orientations(
    R_world_sensor: ArrayLike,
    *,
    tilt: float = math.radians(40.0),
    gravity: ArrayLike = GRAVITY,
) -> list[FloatArray]:
    """Seven static orientations for :func:`fit_load`: the pose itself and the pose tilted by
    ``tilt`` (rad) forwards, backwards and sideways about two horizontal world axes, and about
    the two diagonals. Rotations are about the sensor origin; the caller checks reach.

    Raises:
        LoadIdentError: the set would not be well conditioned (``tilt`` too small).
    """
    r0 = _rotations(np.asarray(R_world_sensor, dtype=np.float64)[None])[0]
    g = np.asarray(gravity, dtype=np.float64)
    up = -g / np.linalg.norm(g)
    h1 = np.cross(up, r0[:, 0]) if abs(up @ r0[:, 0]) < 0.9 else np.cross(up, r0[:, 1])
    h1 /= np.linalg.norm(h1)
    h2 = np.cross(up, h1)
    axes = [h1, -h1, h2, -h2, h1 + h2, h1 - h2]
    out = [r0] + [_axis_angle(a, tilt) @ r0 for a in axes]
    cond = excitation(np.array(out), gravity)
    if not cond <= MAX_CONDITION:
        raise LoadIdentError(f"tilt {tilt:.3f} rad gives condition {cond:.3g}: tilt more")
    return out
