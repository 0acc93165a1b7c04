"""The actuator alone (limits → IK → target) on the exp1 arm, without a cycle or a robot.

Numbers from exp1's [safety]: 2 mm per step, 0.1 m/s, the box x ∈ [0.3, 1.5], y ∈ [−0.8, 0.8],
z ∈ [0, 1.5] m, 5 IK failures in a row fault.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from forceplan.service.config import ExperimentConfig, load_experiment
from forceplan.service.core.actuation import ArmActuator, Reference
from forceplan.service.core.arm import make_arm_parts
from forceplan.service.core.robot import RobotMode
from forceplan.service.core.sensing import ArmState

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "exp1_rigid_circle.toml"
Q0 = np.array([0.1, 0.3, 0.2, 0.1, 0.6, -0.2])  # a generic pose, far from singularities


@pytest.fixture(scope="module")
def config() -> ExperimentConfig:
    return load_experiment(CONFIG)


def _actuator(
    config: ExperimentConfig, feedforward: bool = True, counters: Counter[str] | None = None
) -> ArmActuator:
    parts = make_arm_parts(config, "rob1")
    counts = Counter[str]() if counters is None else counters
    return ArmActuator(parts.kinematics, parts.supervisor, config.safety, feedforward, counts)


def _state(actuator: ArmActuator, q: np.ndarray = Q0) -> ArmState:
    pose = actuator.kinematics.tcp_pose(q)
    return ArmState(
        t=1.0,
        epoch=1,
        q=q.copy(),
        x=pose.translation.copy(),
        R=pose.rotation.copy(),
        R_world_sensor=np.eye(3),
        force=np.zeros(3),
        force_t=1.0,
        force_problem=None,
        motors_on=True,
        mode=RobotMode.RUNNING,
    )


def _reference(x_d: np.ndarray, R_d: np.ndarray, velocity: np.ndarray | None = None) -> Reference:
    v = np.zeros(3) if velocity is None else velocity
    return Reference(x_0=x_d, x_d=x_d, R_d=R_d, velocity=v, f_d=np.zeros(3))


def test_hold_commands_the_measured_pose_with_no_feedforward(config: ExperimentConfig) -> None:
    act = _actuator(config)
    state = _state(act)
    act.hold(state)
    target = act.target()
    assert np.array_equal(target.joints, Q0)
    assert np.array_equal(target.position, state.x)
    assert target.joint_speeds is None
    assert target.cartesian_speeds is not None
    assert np.array_equal(target.cartesian_speeds, np.zeros(6))
    state.q[0] += 1.0  # the held target is a copy: the next reading does not move it
    state.x[0] += 1.0
    assert act.target().joints[0] == pytest.approx(0.1)
    assert act.target().position[0] == pytest.approx(target.position[0])


def test_a_short_move_is_taken_as_is_and_a_long_one_is_cut(config: ExperimentConfig) -> None:
    counters: Counter[str] = Counter()
    act = _actuator(config, counters=counters)
    state = _state(act)
    act.hold(state)
    near = state.x + np.array([0.0, 0.001, 0.0])
    assert act.move(_reference(near, state.R), 0.04) is None
    assert act.x_d == pytest.approx(near)
    assert counters["reference_rate_limited"] == 0
    far = near + np.array([0.0, 0.0, 0.01])  # 10 mm: cut to 2 mm from where it is now
    assert act.move(_reference(far, state.R), 0.04) is None
    assert act.x_d == pytest.approx(near + np.array([0.0, 0.0, 0.002]), abs=1e-12)
    assert counters["reference_rate_limited"] == 1
    act.move(_reference(far, state.R), 0.04)  # still 8 mm away: cut again, counted again
    assert counters["reference_rate_limited"] == 2


def test_a_zero_dt_still_moves_at_the_speed_limit_for_a_millisecond(
    config: ExperimentConfig,
) -> None:
    """dt is floored at 1 ms: 0.1 m/s · 1 ms = 0.1 mm, not a frozen reference."""
    act = _actuator(config)
    state = _state(act)
    act.hold(state)
    act.move(_reference(state.x + np.array([0.01, 0.0, 0.0]), state.R), 0.0)
    assert act.x_d - state.x == pytest.approx([1e-4, 0.0, 0.0], abs=1e-12)


def test_a_reference_outside_the_box_is_refused_and_changes_nothing(
    config: ExperimentConfig,
) -> None:
    """From just inside z = 0, a step down leaves the box: refused, unless it is a retract."""
    act = _actuator(config)
    state = _state(act)
    act.hold(state)
    act.x_d = np.array([0.9, 0.0, 0.001])
    x_d, R_d = act.x_d, act.R_d
    down = _reference(np.array([0.9, 0.0, -0.001]), np.eye(3), np.array([0.0, 0.0, -0.1]))
    problem = act.move(down, 0.04)
    assert problem is not None and "outside the workspace box" in problem
    assert act.x_d is x_d and act.R_d is R_d
    assert np.array_equal(act.velocity, np.zeros(3))
    assert act.move(down, 0.04, check_workspace=False) is None
    assert act.x_d == pytest.approx([0.9, 0.0, -0.001])
    assert act.R_d is down.R_d
    assert act.velocity is down.velocity


def test_solve_reaches_the_reference_and_feeds_forward_its_speed(
    config: ExperimentConfig,
) -> None:
    """The joint target puts the TCP on x_d with R_d; the joint speeds move the TCP at the
    reference's velocity without turning it: J q̇ = (v, 0)."""
    act = _actuator(config)
    state = _state(act)
    act.hold(state)
    v = np.array([0.01, -0.02, 0.005])
    goal = state.x + np.array([0.001, 0.0, -0.001])
    assert act.move(_reference(goal, state.R, v), 0.04) is None
    assert act.solve() is None
    target = act.target()
    pose = act.kinematics.tcp_pose(target.joints)
    assert pose.translation == pytest.approx(goal, abs=1e-6)
    assert pose.rotation == pytest.approx(state.R, abs=1e-5)
    assert target.joint_speeds is not None
    twist = act.kinematics.jacobian(target.joints) @ target.joint_speeds
    assert twist == pytest.approx(np.concatenate((v, np.zeros(3))), abs=1e-9)
    assert target.cartesian_speeds is not None
    assert np.array_equal(target.cartesian_speeds, [0.01, -0.02, 0.005, 0.0, 0.0, 0.0])
    act.stop_feedforward()
    assert act.target().joint_speeds is None
    assert np.array_equal(np.asarray(act.target().cartesian_speeds), np.zeros(6))


def test_without_speed_feedforward_no_joint_speeds_are_sent(config: ExperimentConfig) -> None:
    act = _actuator(config, feedforward=False)
    state = _state(act)
    act.hold(state)
    act.move(_reference(state.x, state.R, np.array([0.01, 0.0, 0.0])), 0.04)
    assert act.solve() is None
    assert act.target().joint_speeds is None


def test_ik_failures_hold_the_last_target_and_fault_at_the_fifth_in_a_row(
    config: ExperimentConfig,
) -> None:
    """An unreachable x_d (5 m away): the joint target stays, each failure is counted by its
    reason, and the fifth in a row returns the fault; a success in between starts again."""
    counters: Counter[str] = Counter()
    act = _actuator(config, counters=counters)
    state = _state(act)
    act.hold(state)
    act.velocity = np.array([0.01, 0.0, 0.0])
    assert act.solve() is None
    assert act.target().joint_speeds is not None
    reachable, away = act.x_d.copy(), np.array([5.0, 0.0, 1.0])
    act.x_d = away
    for _ in range(4):
        assert act.solve() is None
        assert act.target().joint_speeds is None  # no feed-forward towards a held target
    assert act.target().joints == pytest.approx(Q0, abs=1e-9)
    reason = next(k for k in counters if k.startswith("ik_"))
    assert counters[reason] == 4
    act.x_d = reachable
    assert act.solve() is None  # a success: the count starts again
    act.x_d = away
    for _ in range(4):
        assert act.solve() is None
    assert act.solve() == f"IK failed 5 times ({reason.removeprefix('ik_')})"
    assert counters[reason] == 9


def test_hold_starts_the_ik_failure_count_again(config: ExperimentConfig) -> None:
    act = _actuator(config)
    state = _state(act)
    act.hold(state)
    act.x_d = np.array([5.0, 0.0, 1.0])
    for _ in range(4):
        assert act.solve() is None
    act.hold(state)
    act.x_d = np.array([5.0, 0.0, 1.0])
    for _ in range(4):
        assert act.solve() is None
    assert act.solve() is not None


def test_the_pose_target_is_the_reference_as_a_scalar_first_quaternion(
    config: ExperimentConfig,
) -> None:
    """R_d = 90° about z: q = (cos 45°, 0, 0, sin 45°), w first as EGM and the links want."""
    act = _actuator(config)
    act.hold(_state(act))
    act.R_d = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    s = math.sqrt(0.5)
    assert act.target().quaternion == pytest.approx([s, 0.0, 0.0, s])
