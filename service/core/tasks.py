"""Task references: the nominal path x_0(t) on the surface and the desired force F_d(t).

Both are staged sequences: each stage starts at its `start` time (task clock, s) and, for the
relative primitives (hold, line, sinusoid), from where the previous stage left the reference.
Evaluation returns value and time derivative (the derivative feeds speed feed-forward).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from forceplan.service.config import (
    CircleTrajectory,
    HoldTrajectory,
    LineTrajectory,
    Primitive,
    SinusoidTrajectory,
)
from forceplan.service.core.vec import cross3
from forceplan.service.profiles import ConstantForce, ExponentialForce, ForceProfile, RampForce

FloatArray = NDArray[np.float64]


def _vec(values: Sequence[float]) -> FloatArray:
    return np.asarray(values, dtype=float)


def _smoothstep(u: float) -> tuple[float, float]:
    """Quintic 0→1 with zero end velocity and acceleration; returns (s, ds/du)."""
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2


def _circle_basis(stage: CircleTrajectory, normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The circle's in-plane axes: axis_1 projected on the plane, and normal × it."""
    e1 = _vec(stage.axis_1) - float(np.dot(stage.axis_1, normal)) * normal
    e1 /= np.linalg.norm(e1)
    return e1, cross3(normal, e1)


def _primitive(
    stage: Primitive, origin: FloatArray, tau: float, normal: FloatArray
) -> tuple[FloatArray, FloatArray]:
    match stage:
        case HoldTrajectory():
            return origin.copy(), np.zeros(3)
        case LineTrajectory(displacement=d, duration=duration):
            s, ds = _smoothstep(tau / duration)
            return origin + s * _vec(d), (ds / duration) * _vec(d)
        case CircleTrajectory():
            return _circle(stage, _circle_floats(stage, normal), tau)
        case SinusoidTrajectory(direction=d, amplitude=a, omega=w):
            direction = _vec(d) / np.linalg.norm(d)
            position = origin + a * (1.0 - math.cos(w * tau)) * direction
            return position, a * w * math.sin(w * tau) * direction
    raise TypeError(f"unknown trajectory primitive {stage!r}")


Vec3 = tuple[float, float, float]


def _circle_floats(stage: CircleTrajectory, normal: FloatArray) -> tuple[Vec3, Vec3, Vec3]:
    """The circle's centre and in-plane axes (`_circle_basis`) as floats, for `_circle`."""
    e1, e2 = _circle_basis(stage, normal)
    c0, c1, c2 = _vec(stage.center).tolist()
    a0, a1, a2 = e1.tolist()
    b0, b1, b2 = e2.tolist()
    return (c0, c1, c2), (a0, a1, a2), (b0, b1, b2)


def _circle(
    stage: CircleTrajectory, floats: tuple[Vec3, Vec3, Vec3], tau: float
) -> tuple[FloatArray, FloatArray]:
    """Position and velocity on the circle. In floats, element by element in the order numpy
    took centre + r sin e1 + r cos e2 and r w (cos e1 - sin e2) (the same bits): for 3-vectors
    at every outer step of exp1, cheaper than eight ufunc calls."""
    (c0, c1, c2), (a0, a1, a2), (b0, b1, b2) = floats
    r, w = stage.radius, 2.0 * math.pi / stage.period
    sin, cos = math.sin(w * tau), math.cos(w * tau)
    rs, rc, rw = r * sin, r * cos, r * w
    position = (c0 + rs * a0 + rc * b0, c1 + rs * a1 + rc * b1, c2 + rs * a2 + rc * b2)
    velocity = (rw * (cos * a0 - sin * b0), rw * (cos * a1 - sin * b1), rw * (cos * a2 - sin * b2))
    return np.array(position), np.array(velocity)


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class PathSample:
    position: Final[FloatArray]
    velocity: Final[FloatArray]


class Path:
    """x_0(t): staged primitives, continuous across stages for relative primitives."""

    def __init__(self, stages: Sequence[Primitive], origin: FloatArray, normal: FloatArray) -> None:
        self._stages = list(stages)
        self._normal = np.asarray(normal, dtype=float)
        self._origins: list[FloatArray] = []
        self._circles: dict[int, tuple[Vec3, Vec3, Vec3]] = {}
        current = np.asarray(origin, dtype=float)
        for index, stage in enumerate(self._stages):
            self._origins.append(current)
            if index + 1 < len(self._stages):
                tau = self._stages[index + 1].start - stage.start
                current = _primitive(stage, current, tau, self._normal)[0]

    def __call__(self, t: float) -> PathSample:
        index = 0
        for i, stage in enumerate(self._stages):
            if t >= stage.start:
                index = i
        stage = self._stages[index]
        tau = max(t - stage.start, 0.0)
        if isinstance(stage, CircleTrajectory):  # every cycle of exp1: its axes computed once
            if index not in self._circles:
                self._circles[index] = _circle_floats(stage, self._normal)
            return PathSample(*_circle(stage, self._circles[index], tau))
        position, velocity = _primitive(stage, self._origins[index], tau, self._normal)
        return PathSample(position, velocity)


def _force_stage(stage: ForceProfile, tau: float) -> tuple[float, float]:
    match stage:
        case ConstantForce(value=value):
            return value, 0.0
        case ExponentialForce(initial=f0, rise=rise, rate=rate):
            decay = math.exp(-rate * tau)
            return f0 + rise * (1.0 - decay), rise * rate * decay
        case RampForce(initial=f0, slope=slope):
            return f0 + slope * tau, slope
    raise TypeError(f"unknown force profile {stage!r}")


class ForceSchedule:
    """F_d(t) along the contact normal, N, from staged profiles; returns (value, rate)."""

    def __init__(self, stages: Sequence[ForceProfile]) -> None:
        self._stages = list(stages)
        self.override: float | None = None

    def __call__(self, t: float) -> tuple[float, float]:
        if self.override is not None:
            return self.override, 0.0
        active = self._stages[0]
        for stage in self._stages:
            if t >= stage.start:
                active = stage
        return _force_stage(active, max(t - active.start, 0.0))
