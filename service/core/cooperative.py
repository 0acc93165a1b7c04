"""The cooperative task space of two arms holding one object (paper eq. 40–51), sans I/O.

Absolute quantities describe the object (the mean of the two end effectors), relative ones the
grasp (arm 2 seen from arm 1). All vectors are in the world frame unless a name says otherwise;
rotations are 3×3 matrices. The absolute orientation is arm 1's rotated by half the relative
rotation about its own axis (eq. 41), not an average of Euler angles, so it is exact for any
3-D rotation and reduces to θ_a = ½(θ_1 + θ_2) for rotations about one axis.

Forces and moments are those the environment (the object) exerts on each end effector, as each
wrist sensor reads them. With the grasp axis z pointing from pad 1 to pad 2, a squeezing grasp
then has a positive relative force F_rz (the paper's sign for F_rzd = 5 + 30 (1 − e^(−0.5 t))).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forceplan.service.core.robot import FloatArray


@dataclass(frozen=True, slots=True, eq=False)
class Pose:
    position: FloatArray  # m, world
    rotation: FloatArray  # world ← frame


def absolute_pose(arm_1: Pose, arm_2: Pose) -> Pose:
    """Eq. 40–41: x_a = ½(x_1 + x_2), R_a = R_1 · R_k(k_21, ϑ_21 / 2)."""
    half_turn = 0.5 * pin.log3(arm_1.rotation.T @ arm_2.rotation)
    return Pose(0.5 * (arm_1.position + arm_2.position), arm_1.rotation @ pin.exp3(half_turn))


def relative_pose(arm_1: Pose, arm_2: Pose) -> Pose:
    """Eq. 42–43: x_r = x_2 − x_1 (world), R_r = R_1ᵀ R_2."""
    return Pose(arm_2.position - arm_1.position, arm_1.rotation.T @ arm_2.rotation)


def arm_poses(absolute: Pose, relative_in_absolute: Pose) -> tuple[Pose, Pose]:
    """The end-effector poses that give `absolute` and a relative pose expressed in the
    absolute (object) frame — constant while a rigid grasp holds (eq. 40–43 inverted)."""
    R_a = absolute.rotation
    x_r = R_a @ relative_in_absolute.position
    R_r = relative_in_absolute.rotation
    R_1 = R_a @ pin.exp3(-0.5 * pin.log3(R_r))
    return (
        Pose(absolute.position - 0.5 * x_r, R_1),
        Pose(absolute.position + 0.5 * x_r, R_1 @ R_r),
    )


def relative_in_absolute(arm_1: Pose, arm_2: Pose) -> Pose:
    """The relative pose in the absolute frame: what `arm_poses` takes back."""
    absolute = absolute_pose(arm_1, arm_2)
    relative = relative_pose(arm_1, arm_2)
    return Pose(absolute.rotation.T @ relative.position, relative.rotation)


def absolute_twist(
    v_1: FloatArray, w_1: FloatArray, v_2: FloatArray, w_2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eq. 44–45: the object's linear and angular velocity, the mean of the two arms'."""
    return 0.5 * (v_1 + v_2), 0.5 * (w_1 + w_2)


def relative_twist(
    v_1: FloatArray, w_1: FloatArray, v_2: FloatArray, w_2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eq. 46–47: arm 2's velocity relative to arm 1's."""
    return v_2 - v_1, w_2 - w_1


def arm_twists(
    v_a: FloatArray, w_a: FloatArray, v_r: FloatArray, w_r: FloatArray
) -> tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]:
    """Eq. 44–47 inverted: ((v_1, ω_1), (v_2, ω_2))."""
    return (v_a - 0.5 * v_r, w_a - 0.5 * w_r), (v_a + 0.5 * v_r, w_a + 0.5 * w_r)


def absolute_wrench(wrench_1: FloatArray, wrench_2: FloatArray) -> FloatArray:
    """Eq. 48–49: F_a = F_1 + F_2, n_a = n_1 + n_2 (6-vectors, force then moment)."""
    return np.add(wrench_1, wrench_2, dtype=np.float64)


def relative_wrench(wrench_1: FloatArray, wrench_2: FloatArray) -> FloatArray:
    """Eq. 50–51: F_r = ½(F_2 − F_1), n_r = ½(n_2 − n_1): the internal (grasp) wrench."""
    return 0.5 * np.subtract(wrench_2, wrench_1, dtype=np.float64)


def arm_wrenches(absolute: FloatArray, relative: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. 48–51 inverted: the per-arm desired wrenches. F_a = 0 is a decoupled grasp: each
    arm takes half of any absolute (external) wrench and ± the relative one."""
    half = 0.5 * np.asarray(absolute, dtype=float)
    relative = np.asarray(relative, dtype=float)
    return half - relative, half + relative
