"""The real cell: `[cell]` (the drawing, all the service knows) moved by `[sim.truth]`'s errors.

A pose error is a small displacement of the frame in its own axes: true = nominal · E(xyz, rpy).
The object rests where the true holder puts it: its nominal pose relative to the nominal
holder, carried to the true holder, then seated on the support (a box by its lowest corner,
a ball on the three pins), so a size error changes its height as it would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.adapters.cellfile import CellConfig, ObjectConfig, Vec3
from forceplan.sim_robot.plant import rpy_to_matrix
from forceplan.sim_robot.world_config import ObjectPhysics, PoseError, TruthConfig

F64 = NDArray[np.float64]


def se3(xyz: Vec3 | F64, rpy: Vec3 | F64) -> pin.SE3:
    return pin.SE3(rpy_to_matrix(rpy), np.array(xyz, dtype=np.float64))


def perturb(nominal: pin.SE3, error: PoseError) -> pin.SE3:
    out: pin.SE3 = nominal * se3(error.xyz, error.rpy)
    return out


@dataclass(frozen=True)
class TrueObject:
    kind: str
    half: F64 | None  # box half-extents (body axes)
    radius: float | None  # sphere
    mass: float
    inertia: F64
    pose: pin.SE3  # at rest, at the start


@dataclass(frozen=True)
class TrueWorld:
    bases: dict[str, pin.SE3]
    obj: TrueObject | None
    holder: pin.SE3 | None
    fixture: pin.SE3 | None
    truth: TruthConfig
    fixture_stroke: float | None = None
    fixture_clearance: float = 0.0

    def base(self, name: str, nominal: pin.SE3) -> pin.SE3:
        return self.bases.get(name, nominal)


def true_world(cell: CellConfig, physics: ObjectPhysics, truth: TruthConfig) -> TrueWorld:
    bases = {
        a.name: perturb(se3(a.base_xyz, a.base_rpy), truth.base_error.get(a.name, PoseError()))
        for a in cell.arms
    }
    holder = (
        perturb(se3(cell.holder.xyz, cell.holder.rpy), truth.holder_error) if cell.holder else None
    )
    fixture = (
        perturb(se3(cell.fixture.xyz, cell.fixture.rpy), truth.fixture_error)
        if cell.fixture
        else None
    )
    obj = _true_object(cell, physics, truth, holder) if cell.object else None
    stroke = cell.fixture.stroke if cell.fixture else None
    clearance = cell.fixture.clearance if cell.fixture else 0.0
    return TrueWorld(bases, obj, holder, fixture, truth, stroke, clearance)


def _true_object(
    cell: CellConfig, physics: ObjectPhysics, truth: TruthConfig, holder: pin.SE3 | None
) -> TrueObject:
    nominal = cell.object
    assert nominal is not None
    mass = nominal.mass + truth.object_mass_error
    if mass <= 0.0:
        raise ValueError("sim.truth.object_mass_error leaves no mass")
    half: F64 | None = None
    radius: float | None = None
    if nominal.kind == "box":
        assert nominal.size is not None
        half = (np.array(nominal.size) + np.array(truth.object_size_error)) / 2.0
    else:
        radius = ((nominal.diameter or 0.0) + truth.object_diameter_error) / 2.0
    inertia = _inertia(nominal, mass, half, radius)
    pose = se3(nominal.xyz, nominal.rpy)
    if holder is not None and cell.holder is not None:
        pose = holder * se3(cell.holder.xyz, cell.holder.rpy).inverse() * pose
        pose = _seat(pose, holder, half, radius, physics.holder.pin_radius)
    return TrueObject(nominal.kind, half, radius, mass, inertia, pose)


def _inertia(nominal: ObjectConfig, mass: float, half: F64 | None, radius: float | None) -> F64:
    """The configured inertia scaled with the mass, else a solid box or thin shell of the true
    size."""
    if nominal.inertia is not None:
        return np.array(nominal.inertia) * (mass / nominal.mass)
    if half is not None:
        x, y, z = (2.0 * half).tolist()
        return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    r = radius or 0.0
    return np.full(3, 2.0 / 3.0 * mass * r * r)


def _seat(
    pose: pin.SE3, holder: pin.SE3, half: F64 | None, radius: float | None, pin_radius: float
) -> pin.SE3:
    """Put the object on the support: touching it, without pressing into it."""
    n = holder.rotation[:, 2]
    level = float(n @ holder.translation)
    if half is not None:
        lowest = float(n @ pose.translation) - float(np.abs(pose.rotation.T @ n) @ half)
        return pin.SE3(pose.rotation, pose.translation + (level - lowest) * n)
    r = radius or 0.0
    if r <= pin_radius:
        raise ValueError("the ball is smaller than its stand (sim.object.holder.pin_radius)")
    height = math.sqrt(r * r - pin_radius * pin_radius)
    return pin.SE3(pose.rotation, holder.translation + height * n)
