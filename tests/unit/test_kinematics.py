"""Tests of forceplan.service.core.kinematics against an independent model of the ABB IRB 2400.

The reference forward kinematics is a product of exponentials written here with plain numpy
from the ROS-Industrial numbers (abb_irb2400_support): it shares nothing with pinocchio or the
URDF parser, so a wrong joint origin, axis or tool0 rotation in the URDF shows up here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

from forceplan.service.core.kinematics import (
    SINGULAR_SIGMA_MIN,
    ArmKinematics,
    IkOptions,
    IkResult,
)

URDF = Path(__file__).resolve().parents[2] / "configs" / "robots" / "irb2400.urdf"

Array = NDArray[np.float64]

# ROS-Industrial abb_irb2400_support (irb2400_macro.xacro), in SI units.
ROS_LOWER = np.array([-3.1416, -1.7453, -1.0472, -3.49, -2.0944, -6.9813])
ROS_UPPER = np.array([3.1416, 1.9199, 1.1345, 3.49, 2.0944, 6.9813])
ROS_VELOCITY = np.array([2.618, 2.618, 2.618, 6.2832, 6.2832, 7.854])

# IRB 2400 geometry (m): shoulder offset a1, shoulder height d1, lower arm a2, elbow offset a3,
# forearm d4, wrist-to-flange d6.
A1, D1, A2, A3, D4, D6 = 0.100, 0.615, 0.705, 0.135, 0.755, 0.085


def _hat(w: Array) -> Array:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rot(axis: Array, angle: float) -> Array:
    """Rodrigues' formula."""
    k = _hat(axis / np.linalg.norm(axis))
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _log_so3(r: Array) -> Array:
    """Rotation vector of a rotation matrix (angle below pi)."""
    c = max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))
    angle = math.acos(c)
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return v / 2.0
    return v * angle / (2.0 * math.sin(angle))


def _screw_exp(w: Array, point: Array, angle: float) -> Array:
    """Homogeneous transform of a rotation by angle about the axis w through point."""
    t = np.eye(4)
    r = _rot(w, angle)
    t[:3, :3] = r
    t[:3, 3] = point - r @ point
    return t


# Space-frame screw axes (direction, a point on the axis) in the zero pose, and the tool0
# pose in the zero pose: z out of the flange (along base x), x up (along base -z).
_EX, _EY, _EZ = np.eye(3)
_SCREWS = [
    (_EZ, np.zeros(3)),
    (_EY, np.array([A1, 0.0, D1])),
    (_EY, np.array([A1, 0.0, D1 + A2])),
    (_EX, np.array([A1, 0.0, D1 + A2 + A3])),
    (_EY, np.array([A1 + D4, 0.0, D1 + A2 + A3])),
    (_EX, np.array([A1 + D4 + D6, 0.0, D1 + A2 + A3])),
]
_HOME = np.eye(4)
_HOME[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
_HOME[:3, 3] = [A1 + D4 + D6, 0.0, D1 + A2 + A3]


def reference_tool0(q: Array) -> Array:
    """tool0 in the robot base, by the product of exponentials (4x4)."""
    t = np.eye(4)
    for (w, p), angle in zip(_SCREWS, q, strict=True):
        t = t @ _screw_exp(w, p, float(angle))
    return t @ _HOME


def _wrist_centre(q: Array) -> Array:
    t = reference_tool0(q)
    return t[:3, 3] - D6 * t[:3, 2]


def _se3(t: Array) -> pin.SE3:
    return pin.SE3(t[:3, :3].copy(), t[:3, 3].copy())


@pytest.fixture(scope="module")
def arm() -> ArmKinematics:
    return ArmKinematics(URDF)


@pytest.fixture(scope="module")
def iterative_arm() -> ArmKinematics:
    """The arm without its closed form: every IK is the Levenberg-Marquardt iteration."""
    return ArmKinematics(URDF, closed_form=False)


@pytest.fixture(scope="module")
def cell_arm() -> ArmKinematics:
    """An arm with a non-trivial base pose and a 0.2 m probe with a tilted TCP."""
    base = pin.SE3(_rot(np.array([0.2, -0.3, 1.0]), 0.7), np.array([0.5, -1.2, 0.3]))
    tcp = pin.SE3(_rot(np.array([1.0, 0.0, 0.0]), 0.3), np.array([0.01, -0.02, 0.2]))
    return ArmKinematics(URDF, base=base, tcp=tcp)


def _random_q(rng: np.random.Generator, arm: ArmKinematics) -> Array:
    return rng.uniform(arm.lower, arm.upper)


def _regular_q(rng: np.random.Generator, arm: ArmKinematics) -> Array:
    """A configuration away from singularities, chosen by geometry only: |q5| > 0.1 rad and the
    wrist centre more than 0.15 m from axis 1 (the elbow singularity is outside joint 3's
    range on the IRB 2400)."""
    while True:
        q = _random_q(rng, arm)
        if abs(q[4]) > 0.1 and float(np.hypot(*_wrist_centre(q)[:2])) > 0.15:
            return q


def _check_within_limits(arm: ArmKinematics, r: IkResult) -> None:
    assert np.all(np.isfinite(r.q))
    assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper)


# -- model ------------------------------------------------------------------------------------


def test_model_limits_match_ros_industrial(arm: ArmKinematics) -> None:
    assert arm.nq == 6
    assert arm.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    np.testing.assert_array_equal(arm.lower, ROS_LOWER)
    np.testing.assert_array_equal(arm.upper, ROS_UPPER)
    np.testing.assert_array_equal(arm.velocity_limit, ROS_VELOCITY)


def test_urdf_mass_total_and_positive_inertias() -> None:
    model = pin.buildModelFromUrdf(str(URDF))
    assert sum(model.inertias[i].mass for i in range(1, model.njoints)) < 380.0
    for i in range(1, model.njoints):
        inertia = np.asarray(model.inertias[i].inertia)
        assert model.inertias[i].mass > 0.0
        assert np.all(np.linalg.eigvalsh(inertia) > 0.0)


def test_zero_pose(arm: ArmKinematics) -> None:
    t = arm.tool0_pose(np.zeros(6))
    np.testing.assert_allclose(t.translation, [0.94, 0.0, 1.455], atol=1e-12)
    np.testing.assert_allclose(t.rotation, _HOME[:3, :3], atol=1e-12)


# -- forward kinematics -------------------------------------------------------------------------


def test_fk_tool0_against_product_of_exponentials(arm: ArmKinematics) -> None:
    rng = np.random.default_rng(11)
    for _ in range(40):
        q = _random_q(rng, arm)
        ref = reference_tool0(q)
        got = arm.tool0_pose(q)
        np.testing.assert_allclose(got.translation, ref[:3, 3], atol=1e-9)
        np.testing.assert_allclose(got.rotation, ref[:3, :3], atol=1e-9)


def test_fk_with_base_and_tcp(cell_arm: ArmKinematics) -> None:
    rng = np.random.default_rng(12)
    base = cell_arm.base.homogeneous
    tcp = cell_arm.tcp.homogeneous
    for _ in range(20):
        q = _random_q(rng, cell_arm)
        ref_tool0 = base @ reference_tool0(q)
        ref_tcp = ref_tool0 @ tcp
        np.testing.assert_allclose(cell_arm.tool0_pose(q).homogeneous, ref_tool0, atol=1e-9)
        np.testing.assert_allclose(cell_arm.tcp_pose(q).homogeneous, ref_tcp, atol=1e-9)


def test_with_tcp_keeps_base(cell_arm: ArmKinematics) -> None:
    probe = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3]))
    other = cell_arm.with_tcp(probe)
    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, -0.6])
    expected = cell_arm.tool0_pose(q) * probe
    np.testing.assert_allclose(other.tcp_pose(q).homogeneous, expected.homogeneous, atol=1e-12)


def test_jacobian_against_finite_differences(cell_arm: ArmKinematics) -> None:
    rng = np.random.default_rng(13)
    h = 1e-6
    for _ in range(10):
        q = _random_q(rng, cell_arm)
        jac = cell_arm.jacobian(q)
        assert jac.shape == (6, 6)
        fd = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            plus, minus = cell_arm.tcp_pose(q + dq), cell_arm.tcp_pose(q - dq)
            fd[:3, i] = (plus.translation - minus.translation) / (2 * h)
            fd[3:, i] = _log_so3(plus.rotation @ minus.rotation.T) / (2 * h)  # world omega
        np.testing.assert_allclose(jac, fd, atol=1e-6)


def test_manipulability_and_singularity_measure(arm: ArmKinematics) -> None:
    regular = np.array([0.2, 0.3, 0.2, 0.5, 0.8, 0.1])
    wrist_singular = regular.copy()
    wrist_singular[4] = 0.0
    assert arm.manipulability(regular) > 1e-3
    assert arm.singularity_measure(regular) > 10 * SINGULAR_SIGMA_MIN
    assert arm.manipulability(wrist_singular) < 1e-12
    assert arm.singularity_measure(wrist_singular) < 1e-12


# -- inverse kinematics -------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["arm", "cell_arm", "iterative_arm"])
def test_ik_round_trips_stay_on_the_seed_branch(which: str, request: pytest.FixtureRequest) -> None:
    arm: ArmKinematics = request.getfixturevalue(which)
    rng = np.random.default_rng(14)
    n = 300 if which == "cell_arm" else 1000
    for _ in range(n):
        q = _regular_q(rng, arm)
        target = arm.tcp_pose(q)
        seed = np.clip(q + rng.uniform(-0.05, 0.05, 6), arm.lower, arm.upper)
        r = arm.ik(target, seed)
        assert r.ok, (r, q)
        assert r.reason == "converged"
        _check_within_limits(arm, r)
        reached = arm.tcp_pose(r.q)
        assert np.linalg.norm(reached.translation - target.translation) < 1e-6
        assert np.linalg.norm(pin.log3(reached.rotation.T @ target.rotation)) < 1e-6
        assert r.position_error < 1e-6 and r.rotation_error < 1e-6
        # the seed's branch: the very configuration the target was made from
        np.testing.assert_allclose(r.q, q, atol=1e-6)


def test_ik_from_the_solution_takes_no_step(arm: ArmKinematics) -> None:
    q = np.array([0.2, 0.3, 0.2, 0.5, 0.8, 0.1])
    r = arm.ik(arm.tcp_pose(q), q)
    assert r.ok and r.iterations == 0 and r.solver == "closed_form"
    np.testing.assert_allclose(r.q, q, atol=1e-12)
    r = arm.ik_iterative(arm.tcp_pose(q), q)
    assert r.ok and r.iterations == 0 and r.solver == "iterative"
    np.testing.assert_array_equal(r.q, q)


def test_ik_other_branch_seeds_give_other_valid_solutions(arm: ArmKinematics) -> None:
    """A wrist-flipped seed gives the flipped solution (same pose), never a mixture."""
    q = np.array([0.2, 0.3, 0.2, 0.5, 0.8, 0.1])
    flipped = np.array([q[0], q[1], q[2], q[3] - math.pi, -q[4], q[5] + math.pi])
    target = arm.tcp_pose(q)
    r = arm.ik(target, flipped + 0.03)
    assert r.ok
    np.testing.assert_allclose(r.q, flipped, atol=1e-6)


@pytest.mark.parametrize("which", ["arm", "iterative_arm"])
def test_ik_out_of_reach(which: str, request: pytest.FixtureRequest) -> None:
    arm: ArmKinematics = request.getfixturevalue(which)
    seed = np.array([0.0, 0.2, 0.1, 0.0, 0.5, 0.0])
    target = pin.SE3(np.eye(3), np.array([3.0, 0.0, 1.0]))
    r = arm.ik(target, seed)
    assert not r.ok and r.reason == "unreachable"
    assert r.position_error > 1.0
    _check_within_limits(arm, r)


@pytest.mark.parametrize("offset", [0.05, 0.0])
@pytest.mark.parametrize("which", ["arm", "iterative_arm"])
def test_ik_wrist_singular_target(
    which: str, request: pytest.FixtureRequest, offset: float
) -> None:
    arm: ArmKinematics = request.getfixturevalue(which)
    q = np.array([0.3, 0.2, 0.1, 0.5, 0.0, -0.4])
    r = arm.ik(arm.tcp_pose(q), q + offset)
    assert not r.ok and r.reason == "singular"
    _check_within_limits(arm, r)


def test_ik_near_but_not_at_the_wrist_singularity_converges(arm: ArmKinematics) -> None:
    q = np.array([0.3, 0.2, 0.1, 0.5, 0.05, -0.4])
    r = arm.ik(arm.tcp_pose(q), q + 0.02)
    assert r.ok
    np.testing.assert_allclose(r.q, q, atol=1e-6)


@pytest.mark.parametrize("which", ["arm", "iterative_arm"])
def test_ik_elbow_stretched_target(which: str, request: pytest.FixtureRequest) -> None:
    arm: ArmKinematics = request.getfixturevalue(which)
    # Forearm in line with the lower arm: q3 = -atan2(d4, a3) = -1.394 rad, beyond joint 3's
    # lower limit (-1.047): the stretched pose exists geometrically but is singular (and
    # outside the limits), whatever the seed.
    q3_stretched = -math.atan2(D4, A3)
    q = np.array([0.3, 0.2, q3_stretched, 0.5, 0.6, -0.4])
    target = _se3(reference_tool0(q))
    for seed in (np.clip(q + 0.05, arm.lower, arm.upper), np.array([0.3, 0.2, -1.0, 0.5, 0.6, 0])):
        r = arm.ik(target, seed)
        assert not r.ok and r.reason == "singular", r
        _check_within_limits(arm, r)


@pytest.mark.parametrize("which", ["arm", "iterative_arm"])
def test_ik_shoulder_singular_target(which: str, request: pytest.FixtureRequest) -> None:
    arm: ArmKinematics = request.getfixturevalue(which)
    """Wrist centre on axis 1: q1 is undetermined."""
    q = np.array([0.4, 0.0, 0.5, 0.3, 0.7, 0.2])
    lo, hi = -1.5, -0.8  # wrist centre x changes sign between these q2 (see the arm plane)
    for _ in range(80):
        q[1] = 0.5 * (lo + hi)
        if float(np.hypot(*_wrist_centre(q)[:2])) == 0.0:
            break
        x_plane = float(np.dot(_wrist_centre(q)[:2], [math.cos(q[0]), math.sin(q[0])]))
        lo, hi = (lo, q[1]) if x_plane > 0.0 else (q[1], hi)
    assert float(np.hypot(*_wrist_centre(q)[:2])) < 1e-12
    r = arm.ik(arm.tcp_pose(q), q + 0.02)
    assert not r.ok and r.reason == "singular"


def test_ik_non_finite_target_and_seed(arm: ArmKinematics) -> None:
    seed = np.array([0.0, 0.2, 0.1, 0.0, 0.5, 0.0])
    nan_target = pin.SE3(np.eye(3), np.array([np.nan, 0.0, 1.0]))
    r = arm.ik(nan_target, seed)
    assert not r.ok and r.reason == "non_finite_target"
    np.testing.assert_array_equal(r.q, seed)
    good_target = arm.tcp_pose(seed)
    r = arm.ik(good_target, np.array([np.nan, 0.2, 0.1, 0.0, 0.5, np.inf]))
    assert not r.ok and r.reason == "non_finite_target"
    _check_within_limits(arm, r)


def test_ik_invalid_rotation(arm: ArmKinematics) -> None:
    seed = np.array([0.0, 0.2, 0.1, 0.0, 0.5, 0.0])
    bad = pin.SE3.Identity()
    bad.rotation = 2.0 * np.eye(3)
    r = arm.ik(bad, seed)
    assert not r.ok and r.reason == "invalid_target"


@pytest.mark.parametrize("which", ["arm", "iterative_arm"])
def test_ik_blocked_by_a_joint_limit(which: str, request: pytest.FixtureRequest) -> None:
    arm: ArmKinematics = request.getfixturevalue(which)
    # Joint 6 at 6.9 rad (limit 6.9813); the target needs q6 = 7.2 rad on this branch. The
    # same pose exists with q6 = 7.2 - 2 pi, but not on the seed's branch.
    q = np.array([0.3, 0.2, 0.1, 0.5, 0.6, 6.9])
    beyond = q.copy()
    beyond[5] = 7.2
    target = _se3(reference_tool0(beyond))
    r = arm.ik(target, q)
    _check_within_limits(arm, r)
    if r.ok:  # only acceptable if it found a genuine solution within the limits
        assert np.linalg.norm(arm.tcp_pose(r.q).translation - target.translation) < 1e-6
    else:
        assert r.reason == "joint_limits"


def test_ik_seed_outside_the_limits_is_clamped(arm: ArmKinematics) -> None:
    q = np.array([0.3, 0.2, 0.1, 0.5, 0.6, 0.0])
    seed = q.copy()
    seed[2] = 3.0  # far beyond joint 3's upper limit
    r = arm.ik(arm.tcp_pose(q), seed)
    _check_within_limits(arm, r)


def test_ik_wrong_seed_shape_raises(arm: ArmKinematics) -> None:
    with pytest.raises(ValueError, match="shape"):
        arm.ik(pin.SE3.Identity(), np.zeros(5))


def test_ik_never_raises_for_random_targets(arm: ArmKinematics) -> None:
    """Random poses (many unreachable or out of limits): always a finite, in-limit result."""
    rng = np.random.default_rng(15)
    for _ in range(100):
        rotation = pin.exp3(rng.normal(size=3))
        target = pin.SE3(rotation, rng.uniform(-2.0, 2.0, 3))
        r = arm.ik(target, _random_q(rng, arm), IkOptions(max_iterations=20))
        _check_within_limits(arm, r)
        if r.ok:
            assert r.position_error < 1e-6 and r.rotation_error < 1e-6


@pytest.mark.parametrize("which", ["arm", "cell_arm", "iterative_arm"])
def test_ik_pose_is_ik_without_the_se3(which: str, request: pytest.FixtureRequest) -> None:
    """The per-cycle entry (rotation and translation arrays) answers exactly as ``ik``, near
    seeds and far ones (other branches, the iteration)."""
    arm: ArmKinematics = request.getfixturevalue(which)
    rng = np.random.default_rng(21)
    for i in range(60):
        q = _random_q(rng, arm)
        target = arm.tcp_pose(q)
        seed = q + rng.uniform(-1.0, 1.0, 6) * (0.02 if i % 2 else 1.0)
        options = IkOptions(position_tol=1e-7, rotation_tol=1e-6)
        a = arm.ik(target, seed, options)
        b = arm.ik_pose(np.asarray(target.rotation), np.asarray(target.translation), seed, options)
        assert (a.ok, a.reason, a.solver, a.iterations) == (b.ok, b.reason, b.solver, b.iterations)
        np.testing.assert_array_equal(a.q, b.q)


@pytest.mark.parametrize("which", ["arm", "cell_arm", "iterative_arm"])
def test_joint_speeds_solve_the_jacobian(which: str, request: pytest.FixtureRequest) -> None:
    """Joint speeds for a translating TCP: J q' = (v, 0), in closed form on the OPW arm (a
    tilted base and TCP included) and by the Jacobian without it; none asked, none given."""
    arm: ArmKinematics = request.getfixturevalue(which)
    rng = np.random.default_rng(22)
    for _ in range(200):
        q = _regular_q(rng, arm)
        v = rng.normal(0.0, 0.1, 3)
        speeds = arm.joint_speeds(q, v)
        assert speeds is not None
        expected = np.linalg.solve(arm.jacobian(q), np.concatenate((v, np.zeros(3))))
        np.testing.assert_allclose(speeds, expected, rtol=1e-9, atol=1e-12)
    q = _regular_q(rng, arm)
    np.testing.assert_array_equal(arm.joint_speeds(q, np.zeros(3)), np.zeros(6))
    assert arm.joint_speeds(q, np.array([np.nan, 0.0, 0.0])) is None


def test_joint_speeds_at_the_wrist_singularity_are_none(arm: ArmKinematics) -> None:
    q = np.array([0.3, 0.2, 0.1, 0.5, 0.0, -0.4])  # q5 = 0: axes 4 and 6 in line
    assert arm.joint_speeds(q, np.array([0.01, 0.0, 0.0])) is None
