"""The cooperative task space (paper eq. 40–51) against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from forceplan.service.core.cooperative import (
    Pose,
    absolute_pose,
    absolute_twist,
    absolute_wrench,
    arm_poses,
    arm_twists,
    arm_wrenches,
    relative_in_absolute,
    relative_pose,
    relative_twist,
    relative_wrench,
)

Z = np.array([0.0, 0.0, 1.0])


def _about_z(angle: float) -> np.ndarray:
    return np.asarray(pin.exp3(angle * Z))


@pytest.mark.parametrize(("theta_1", "theta_2"), [(0.2, 0.8), (-1.0, 1.4), (2.0, 2.9)])
def test_planar_rotations_average_and_subtract(theta_1: float, theta_2: float) -> None:
    """The paper's planar case: θ_a = ½(θ_1 + θ_2), θ_r = θ_2 − θ_1."""
    arm_1 = Pose(np.array([0.4, -0.1, 0.6]), _about_z(theta_1))
    arm_2 = Pose(np.array([1.0, 0.3, 0.8]), _about_z(theta_2))
    absolute = absolute_pose(arm_1, arm_2)
    relative = relative_pose(arm_1, arm_2)
    np.testing.assert_allclose(absolute.position, [0.7, 0.1, 0.7], atol=1e-12)
    np.testing.assert_allclose(absolute.rotation, _about_z(0.5 * (theta_1 + theta_2)), atol=1e-12)
    np.testing.assert_allclose(relative.position, [0.6, 0.4, 0.2], atol=1e-12)
    np.testing.assert_allclose(relative.rotation, _about_z(theta_2 - theta_1), atol=1e-12)


def test_two_arms_facing_each_other() -> None:
    """Pads facing each other across the object: arm 2's frame is arm 1's turned π about x.
    The absolute frame is arm 1's turned π/2 about its x (the half rotation)."""
    R_1 = np.eye(3)
    R_2 = np.asarray(pin.exp3(np.array([math.pi, 0.0, 0.0])))
    absolute = absolute_pose(Pose(np.zeros(3), R_1), Pose(np.array([0.0, 0.0, 0.24]), R_2))
    half = np.asarray(pin.exp3(np.array([math.pi / 2, 0.0, 0.0])))
    np.testing.assert_allclose(absolute.rotation, half, atol=1e-12)
    np.testing.assert_allclose(absolute.position, [0.0, 0.0, 0.12], atol=1e-12)


def test_full_3d_rotation_round_trip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        arm_1 = Pose(rng.normal(size=3), np.asarray(pin.exp3(rng.normal(size=3) * 0.9)))
        arm_2 = Pose(rng.normal(size=3), np.asarray(pin.exp3(rng.normal(size=3) * 0.9)))
        back_1, back_2 = arm_poses(absolute_pose(arm_1, arm_2), relative_in_absolute(arm_1, arm_2))
        for arm, back in ((arm_1, back_1), (arm_2, back_2)):
            np.testing.assert_allclose(back.position, arm.position, atol=1e-9)
            np.testing.assert_allclose(back.rotation, arm.rotation, atol=1e-9)


def test_absolute_rotation_is_halfway_on_the_geodesic() -> None:
    """R_1ᵀR_a and R_aᵀR_2 are the same rotation: the absolute frame is halfway."""
    R_1 = np.asarray(pin.exp3(np.array([0.3, -0.7, 0.2])))
    R_2 = np.asarray(pin.exp3(np.array([-0.5, 0.4, 1.1])))
    R_a = absolute_pose(Pose(np.zeros(3), R_1), Pose(np.zeros(3), R_2)).rotation
    np.testing.assert_allclose(R_1.T @ R_a, R_a.T @ R_2, atol=1e-12)


def test_moving_the_object_moves_both_arms_rigidly() -> None:
    """A rigid grasp: the relative pose in the object frame stays; turning the object 30°
    about world z turns the arms' offset with it."""
    arm_1 = Pose(np.array([0.8, -0.12, 0.7]), np.eye(3))
    arm_2 = Pose(np.array([0.8, 0.12, 0.7]), _about_z(math.pi))
    grasp = relative_in_absolute(arm_1, arm_2)
    start = absolute_pose(arm_1, arm_2)
    turned = Pose(
        start.position + np.array([0.0, 0.0, 0.1]), _about_z(math.pi / 6) @ start.rotation
    )
    new_1, new_2 = arm_poses(turned, grasp)
    assert np.linalg.norm(new_2.position - new_1.position) == pytest.approx(0.24, abs=1e-12)
    offset = new_2.position - new_1.position
    np.testing.assert_allclose(offset, 0.24 * np.array([-0.5, math.sqrt(3) / 2, 0.0]), atol=1e-12)
    np.testing.assert_allclose(0.5 * (new_1.position + new_2.position), [0.8, 0.0, 0.8], atol=1e-12)


def test_twists() -> None:
    v_1, w_1 = np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 0.2])
    v_2, w_2 = np.array([0.3, 0.2, 0.0]), np.array([0.0, 0.0, 0.6])
    v_a, w_a = absolute_twist(v_1, w_1, v_2, w_2)
    v_r, w_r = relative_twist(v_1, w_1, v_2, w_2)
    np.testing.assert_allclose(v_a, [0.2, 0.1, 0.0])
    np.testing.assert_allclose(w_a, [0.0, 0.0, 0.4])
    np.testing.assert_allclose(v_r, [0.2, 0.2, 0.0])
    np.testing.assert_allclose(w_r, [0.0, 0.0, 0.4])
    (b_v1, b_w1), (b_v2, b_w2) = arm_twists(v_a, w_a, v_r, w_r)
    for got, want in ((b_v1, v_1), (b_w1, w_1), (b_v2, v_2), (b_w2, w_2)):
        np.testing.assert_allclose(got, want, atol=1e-15)


def test_wrenches_of_a_squeezing_grasp() -> None:
    """Pads on either side along z (pad 1 below, pad 2 above): squeezing with 35 N the object
    pushes pad 1 down (−z) and pad 2 up (+z). Then F_a = 0 and F_rz = +35 N (eq. 48–51)."""
    wrench_1 = np.array([0.0, 0.0, -35.0, 0.0, 0.0, 0.0])
    wrench_2 = np.array([0.0, 0.0, 35.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(absolute_wrench(wrench_1, wrench_2), np.zeros(6))
    np.testing.assert_allclose(relative_wrench(wrench_1, wrench_2), [0, 0, 35.0, 0, 0, 0])
    desired_1, desired_2 = arm_wrenches(np.zeros(6), np.array([0, 0, 35.0, 0, 0, 0]))
    np.testing.assert_allclose(desired_1, wrench_1)
    np.testing.assert_allclose(desired_2, wrench_2)


def test_an_external_wrench_is_shared_by_both_arms() -> None:
    """Pushing the part into a fixture with 20 N along −x while squeezing with 35 N: each arm
    carries half of the external force and its side of the grasp."""
    absolute = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the fixture pushes back along +x
    relative = np.array([0.0, 0.0, 35.0, 0.0, 0.0, 0.0])
    desired_1, desired_2 = arm_wrenches(absolute, relative)
    np.testing.assert_allclose(desired_1, [10.0, 0, -35.0, 0, 0, 0])
    np.testing.assert_allclose(desired_2, [10.0, 0, 35.0, 0, 0, 0])
    np.testing.assert_allclose(absolute_wrench(desired_1, desired_2), absolute)
    np.testing.assert_allclose(relative_wrench(desired_1, desired_2), relative)
