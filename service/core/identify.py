"""Load identification as an arm does it: the orientations, the readings at rest, the result.

Sans I/O, robot time passed in. An `IdentifyPlan` holds the sensor orientations to visit —
the seven of `propose_orientations` around the arm's orientation at the request, then one
check orientation the fit does not use — and collects, at rest in each, the mean raw reading
(sensor frame) and the measured sensor orientation. `conclude` fits the load on the first
seven and measures the free-space force left at the check orientation with the model the
wrench processor had and with the identified one.

The tool turns about its TCP, which stays where it was: the tip, the part nearest the work,
does not move, and only the flange side sweeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from forceplan.service.core.load_ident import LoadFit, fit_load, propose_orientations
from forceplan.service.core.robot import FloatArray
from forceplan.service.core.supervisor import State
from forceplan.service.core.wrench import WrenchProcessor

DEFAULT_TILT = math.radians(35.0)  # rad: the fit's condition is ≈ 5 (20 at 10°)
MIN_TILT, MAX_TILT = math.radians(10.0), math.radians(60.0)
TURN_SPEED = 0.5  # rad/s, mean tool rotation speed between orientations
SETTLE_S = 0.5  # s at rest at an orientation before its readings count
READ_S = 0.5  # s of readings averaged per orientation
REST_SPEED = 0.01  # rad/s: a joint faster than this is not at rest (the settling restarts)
REST_TIMEOUT_S = 6.0  # s at an orientation without a complete reading at rest ⇒ fault


@dataclass(frozen=True, eq=False)
class LoadIdentResult:
    """One arm's identified load (`fit`: mass kg, com m in tool0, bias N and N·m, residuals,
    condition), at robot time `t`, with the free-space force left at the check orientation
    (N) with the model used before and with the identified one."""

    arm: str
    t: float
    fit: LoadFit
    tilt: float
    check_before: float
    check_after: float

    def summary(self) -> dict[str, Any]:
        """Plain values (status replies, the recording's event)."""
        fit = self.fit
        return {
            "t": self.t,
            "mass": fit.mass,
            "com": fit.com.tolist(),
            "bias": fit.bias.tolist(),
            "residual_force_rms": fit.residual_force_rms,
            "residual_torque_rms": fit.residual_torque_rms,
            "condition": fit.condition,
            "orientations": fit.samples,
            "tilt": self.tilt,
            "check_force_before": self.check_before,
            "check_force_after": self.check_after,
        }

    def describe(self) -> str:
        com_mm = ", ".join(f"{1000.0 * c:.1f}" for c in self.fit.com)
        return (
            f"load identified: {self.fit.mass:.3f} kg, com ({com_mm}) mm, residual "
            f"{self.fit.residual_force_rms:.3f} N rms; free-space force at a check "
            f"orientation {self.check_before:.2f} N before, {self.check_after:.3f} N now"
        )


class Reading:
    """The raw readings and sensor orientations at one orientation, averaged."""

    def __init__(self) -> None:
        self.wrench = np.zeros(6)
        self.rotation = np.zeros((3, 3))
        self.count = 0

    def add(self, raw: FloatArray, R_world_sensor: FloatArray) -> None:
        self.wrench += raw
        self.rotation += R_world_sensor
        self.count += 1

    def mean(self) -> tuple[FloatArray, FloatArray]:
        """The mean wrench, and the mean orientation projected back onto the rotations."""
        u, _, vt = np.linalg.svd(self.rotation / self.count)
        return self.wrench / self.count, np.asarray(u @ vt, dtype=float)


class IdentifyPlan:
    """The orientations to visit (sensor frame in the world), the readings taken so far."""

    def __init__(self, arm: str, R_world_sensor: FloatArray, tilt: float, resume: State) -> None:
        """Raises `LoadIdentError` when `tilt` cannot excite every parameter."""
        self.arm = arm
        self.tilt = tilt
        self.resume = resume  # the resting state to go back to
        self.home = np.asarray(R_world_sensor, dtype=float).copy()
        self.targets = [*propose_orientations(self.home, tilt=tilt), _check(self.home, tilt)]
        self.readings: list[tuple[FloatArray, FloatArray]] = []

    @property
    def next_target(self) -> FloatArray | None:
        """The next orientation to read at; None when every reading is in."""
        done = len(self.readings)
        return self.targets[done] if done < len(self.targets) else None

    def conclude(self, wrench: WrenchProcessor, t: float) -> LoadIdentResult:
        """Fit the load on the fit orientations. Raises `LoadIdentError` (poorly excited, no
        load seen) or `ValueError` (readings unusable); the processor is not changed here."""
        fits = self.readings[:-1]
        fit = fit_load(np.array([r for _, r in fits]), np.array([w for w, _ in fits]))
        raw, R = self.readings[-1]
        before = raw - wrench.bias - wrench.tool_wrench(R)
        identified = WrenchProcessor(fit.tool, cutoff_hz=math.inf)
        after = raw - fit.bias - identified.tool_wrench(R)
        return LoadIdentResult(
            arm=self.arm,
            t=t,
            fit=fit,
            tilt=self.tilt,
            check_before=float(np.linalg.norm(before[:3])),
            check_after=float(np.linalg.norm(after[:3])),
        )


def _check(home: FloatArray, tilt: float) -> FloatArray:
    """An orientation between the fit's tilts (about a horizontal axis 63° from theirs, by
    0.75 tilt, then turned about the tool axis): a reading the fit has not seen."""
    up = np.array([0.0, 0.0, 1.0])
    a = np.cross(up, home[:, 0]) if abs(up @ home[:, 0]) < 0.9 else np.cross(up, home[:, 1])
    a /= np.linalg.norm(a)
    axis = a + 2.0 * np.cross(up, a)
    turned = pin.exp3(0.75 * tilt * axis / np.linalg.norm(axis)) @ home
    return np.asarray(turned @ pin.exp3(np.array([0.0, 0.0, 0.5 * tilt])), dtype=float)
