"""`[controller.position]` and `[controller.admittance]`: the baselines' settings (SI units).

`[controller] law` picks the outer law of a surface task: `"pi"` (the paper's, eq. 22–24, with
`kp` and `ki`), `"position"` (no force control) or `"admittance"` (ROS 2's
`admittance_controller` rule). The baselines and their tuning are in docs/baselines.md.

The admittance defaults are tuned for exp1's cell as a user of ROS's controller would tune
them, critically damped against the contact (docs/baselines.md, "Tuning"):

    contact stiffness  k_c = 1.0e5 N/m    (exp1's [sim.contact], what the user believes)
    spring to the path K   = 200 N/m      (ROS's example order; a force bias of 0.2 N per mm
                                           of surface error along the normal)
    contact loop       ω   = 2.5 rad/s    (half the robot's position bandwidth: EGM's 5 1/s)
    mass               M   = (K + k_c)/ω² = 1.6e4 kg
    damping            D   = 2 √(M (K + k_c)) = 8.0e4 N s/m   (critical against K + k_c)
    damping_ratio      ζ   = D / (2 √(M K)) = √((K + k_c)/K) = 22.38   (ROS's ζ is relative
                                           to the admittance's own spring K)
    joint_damping      b   = 0            (ROS defaults to 5 1/s, which would add b M to D and
                                           double it: the critical damping is already in ζ)
"""

from __future__ import annotations

import math
from typing import Final, Literal

from pydantic import Field, ValidationInfo, field_validator

from forceplan.adapters.cellfile import FileModel, Vec3

Gain = float | Vec3  # one value, or one per task axis (t1, t2, n)

LawName = Literal["pi", "position", "admittance"]

# ROS 2 admittance_controller's declared bounds (admittance_controller_parameters.yaml):
# field -> (low, high, unit).
ROS_BOUNDS: Final = {"mass": (1.0e-4, 1.0e6, "kg"), "stiffness": (0.0, 1.0e8, "N/m")}


def _values(gain: Gain) -> tuple[float, ...]:
    return (float(gain),) if isinstance(gain, float | int) else tuple(gain)


class PositionLawConfig(FileModel):
    """Pure position control of the nominal path: what a user does without force control.

    The probe is commanded onto the drawn surface and, with `press = "nominal"`, into it by the
    penetration that gives the task's force on the contact the user believes in,
    δ(τ) = F_d(τ) / contact_stiffness (a taught path plus a press depth); `"none"` commands the
    drawn surface itself. The measured force never enters the reference."""

    press: Literal["nominal", "none"] = "nominal"
    contact_stiffness: float = Field(default=1.0e5, gt=0.0)  # N/m


class AdmittanceLawConfig(FileModel):
    """M ẍ + D ẋ + K x = F along the selected axes (`controller.force_axes`), with
    D = damping_ratio · 2 √(M K) (ROS's parametrisation), integrated at the outer rate; x is
    added to the nominal reference. Per-axis values in the task frame (t1, t2, n)."""

    mass: Gain = 1.6e4  # kg
    damping_ratio: Gain = 22.38  # ζ = D / (2 √(M K))
    stiffness: Gain = 200.0  # N/m
    joint_damping: float = Field(default=0.0, ge=0.0)  # 1/s, ROS's extra −b ẋ (default there 5)

    @field_validator(*ROS_BOUNDS)
    @classmethod
    def _in_ros_bounds(cls, gain: Gain, info: ValidationInfo) -> Gain:
        name = info.field_name
        assert name is not None
        low, high, unit = ROS_BOUNDS[name]
        if any(not low <= v <= high for v in _values(gain)):
            raise ValueError(f"{name} must be within {low:g}..{high:g} {unit} (ROS's bounds)")
        return gain

    @field_validator("damping_ratio")
    @classmethod
    def _damping_ratio_non_negative(cls, gain: Gain) -> Gain:
        if any(not math.isfinite(v) or v < 0.0 for v in _values(gain)):
            raise ValueError("damping_ratio must be finite and non-negative")
        return gain


def critically_damped(
    contact_stiffness: float, stiffness: float, omega: float
) -> tuple[float, float]:
    """(mass, damping_ratio) that put the admittance against a contact of `contact_stiffness`
    (N/m) at a critically damped double pole at `omega` (rad/s):
    M = (K + k_c)/ω², D = 2 √(M (K + k_c)), ζ = D / (2 √(M K)) = √((K + k_c)/K)."""
    if stiffness <= 0.0:
        raise ValueError("ROS's damping_ratio is relative to the spring: stiffness must be > 0")
    mass = (stiffness + contact_stiffness) / omega**2
    damping = 2.0 * math.sqrt(mass * (stiffness + contact_stiffness))
    return mass, damping / (2.0 * math.sqrt(mass * stiffness))
