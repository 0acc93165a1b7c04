"""The object's absolute reference x_a(τ), R_a(τ) from a cooperative task's staged motions.

Each stage's primitive is relative to where the previous stage left the object, so the
reference is continuous across stages. Rotations are about an axis of the object frame at the
stage's start; angles are relative to that start (eq. 53's offset −a_ϑ2 is where eq. 52 left
the object, so a stage written from it starts at 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forceplan.service.cooperative_config import (
    AXES,
    CooperativeStage,
    ObjectHold,
    ObjectLine,
    ObjectMotion,
    ObjectRotation,
    ObjectSinusoid,
    ObjectWaypoints,
)
from forceplan.service.core.robot import FloatArray

ZERO3 = np.zeros(3)
X_AXIS = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True, slots=True, eq=False)
class ObjectSample:
    position: FloatArray  # m, world
    rotation: FloatArray  # world ← object
    velocity: FloatArray  # m/s, world
    angular_velocity: FloatArray  # rad/s, world


def _quintic(u: float) -> tuple[float, float]:
    """s(u) and ds/du of the rest-to-rest quintic."""
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2


def _waypoints(motion: ObjectWaypoints, tau: float) -> tuple[FloatArray, float, FloatArray, float]:
    points = [ZERO3, *(np.asarray(p, dtype=float) for p in motion.points)]
    turns = [0.0, *(motion.turns or [0.0] * len(motion.points))]
    times = [0.0, *motion.times]
    leg = next((i for i in range(1, len(times)) if tau < times[i]), len(times) - 1)
    length = times[leg] - times[leg - 1]
    s, ds = _quintic((tau - times[leg - 1]) / length)
    if tau >= times[-1]:
        s, ds = 1.0, 0.0
    step, turn = points[leg] - points[leg - 1], turns[leg] - turns[leg - 1]
    position = points[leg - 1] + s * step
    return position, turns[leg - 1] + s * turn, step * ds / length, turn * ds / length


def _motion(
    motion: ObjectMotion, tau: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(displacement, rotation vector in the stage's object frame, velocity, ω in that frame)."""
    match motion:
        case ObjectHold():
            return ZERO3, ZERO3, ZERO3, ZERO3
        case ObjectLine(displacement=d, duration=duration):
            s, ds = _quintic(tau / duration)
            step = np.asarray(d, dtype=float)
            return s * step, ZERO3, step * ds / duration if tau < duration else ZERO3, ZERO3
        case ObjectWaypoints():
            position, turn, velocity, rate = _waypoints(motion, tau)
            return position, turn * X_AXIS, velocity, rate * X_AXIS
        case ObjectRotation(axis=axis, rate=rate, amplitude=a, omega=w):
            unit = np.eye(3)[AXES[axis]]
            if w > 0.0:
                return (
                    ZERO3,
                    a * (1 - math.cos(w * tau)) * unit,
                    ZERO3,
                    a * w * math.sin(w * tau) * unit,
                )
            return ZERO3, rate * tau * unit, ZERO3, rate * unit
        case ObjectSinusoid(direction=d, amplitude=a, omega=w):
            unit = np.asarray(d, dtype=float) / np.linalg.norm(d)
            return (
                a * (1 - math.cos(w * tau)) * unit,
                ZERO3,
                a * w * math.sin(w * tau) * unit,
                ZERO3,
            )
    raise TypeError(f"unknown object motion {motion!r}")


class ObjectPath:
    """x_a(τ), R_a(τ) through the stages, starting from the grasp's measured pose."""

    def __init__(
        self, stages: Sequence[CooperativeStage], position: FloatArray, rotation: FloatArray
    ) -> None:
        self._stages = list(stages)
        self._starts: list[tuple[FloatArray, FloatArray]] = []
        current = (np.asarray(position, dtype=float), np.asarray(rotation, dtype=float))
        for index, stage in enumerate(self._stages):
            self._starts.append(current)
            if index + 1 < len(self._stages):
                sample = self._in_stage(index, self._stages[index + 1].start - stage.start)
                current = (sample.position, sample.rotation)

    def stage_index(self, tau: float) -> int:
        return max(i for i, stage in enumerate(self._stages) if tau >= stage.start or i == 0)

    def stage(self, tau: float) -> CooperativeStage:
        return self._stages[self.stage_index(tau)]

    def __call__(self, tau: float) -> ObjectSample:
        index = self.stage_index(tau)
        return self._in_stage(index, max(tau - self._stages[index].start, 0.0))

    def _in_stage(self, index: int, tau: float) -> ObjectSample:
        position, rotation = self._starts[index]
        shift, turn, velocity, omega = _motion(self._stages[index].motion, tau)
        return ObjectSample(position + shift, rotation @ pin.exp3(turn), velocity, rotation @ omega)
