"""Faults in a task and at a session's start, against an in-memory robot (robot time).

The workspace and IK faults of a task name themselves and leave the arm holding off the
surface; a fault is counted once however often its cause fires; stop at rest changes
nothing but the state; and a session that begins with the tool on the surface (a restarted
daemon) is retracted before anything else.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from forceplan.service.config import ExperimentConfig
from forceplan.service.core.cycle import ArmCycle, CellController
from forceplan.service.core.kinematics import IkOptions, IkResult
from forceplan.service.core.phases import Retract
from forceplan.service.core.robot import FloatArray
from forceplan.service.core.supervisor import State

from .fake_robot import FakeRobot
from .test_cycle import _config, _robot

IN_TRACK_S = 12.0  # exp1's approach and settle take ≈ 6.9 s (test_cell_commands)


def _state(robot: FakeRobot) -> State:
    return robot.controller.state  # a call, so that mypy does not narrow across steps


def _with_safety(config: ExperimentConfig, **changes: object) -> ExperimentConfig:
    return config.model_copy(update={"safety": config.safety.model_copy(update=changes)})


def _holds(robot: FakeRobot, seconds: float) -> bool:
    """The joint target does not change over `seconds` of robot time."""
    records = robot.run(seconds)
    return all(np.array_equal(r.q_d, records[0].q_d) for r in records)


def test_a_reference_leaving_the_workspace_faults_with_its_reason_and_holds() -> None:
    """exp1's circle reaches x = 0.9 + 0.04 sin(2πτ/60) m: a box ending at x = 0.92 m is left
    at τ = 5 s. In contact the fault retracts along the normal (a retract may leave the box:
    moving off the surface is always allowed), then the arm holds."""
    config = _with_safety(_config(duration=20.0), workspace_max=(0.92, 0.8, 1.5))
    robot = _robot(config)
    robot.run(IN_TRACK_S)
    assert _state(robot) is State.TRACK
    robot.run(8.0)
    assert _state(robot) is State.FAULT
    reason = robot.controller.supervisor.fault_reason or ""
    assert "outside the workspace box" in reason
    transitions = [(t.source, t.target) for t in robot.controller.supervisor.take_transitions()]
    assert transitions[-2:] == [(State.TRACK, State.RETRACT), (State.RETRACT, State.FAULT)]
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    assert _holds(robot, 1.0)
    assert robot.controller.counters["faults"] == 1


def test_a_reference_out_of_reach_faults_on_ik_and_the_arm_holds() -> None:
    """The IK is walled off beyond x = 0.93 m (there it answers `unreachable`, as it does
    past the arm's reach): exp1's circle crosses the wall at τ ≈ 8.5 s. Each failed solve
    holds the last target; `max_ik_failures` (5) in a row fault the task with IK in its
    reason; the retract along the normal (x unchanged) is within reach; then the arm holds."""
    robot = _robot(_config(duration=20.0))
    kinematics = robot.controller.kinematics
    solve = kinematics.ik_pose  # the actuator's entry

    def walled(
        rotation: FloatArray, translation: FloatArray, seed: FloatArray, options: IkOptions
    ) -> IkResult:
        result = solve(rotation, translation, seed, options)
        if float(translation[0]) <= 0.93:
            return result
        return replace(result, ok=False, reason="unreachable")

    kinematics.ik_pose = walled  # type: ignore[method-assign,assignment]  # the fault injected
    robot.run(IN_TRACK_S)
    assert _state(robot) is State.TRACK
    robot.run(12.0)
    assert _state(robot) is State.FAULT
    assert robot.controller.supervisor.fault_reason == "IK failed 5 times (unreachable)"
    assert robot.controller.counters["ik_unreachable"] >= 5
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    assert _holds(robot, 1.0)
    assert robot.controller.counters["faults"] == 1


def test_a_fault_that_fires_again_during_its_retract_is_counted_once() -> None:
    """The force limit retracts; the feedback lost during that retract is the same fault
    episode (one count), and the retract is still owed when the robot comes back."""
    robot = _robot(_config(duration=20.0))
    robot.run(IN_TRACK_S)
    robot.controller.task.forces.override = 80.0  # beyond max_force = 40 N
    while _state(robot) is State.TRACK:
        robot.step()
    assert _state(robot) is State.RETRACT
    reason = robot.controller.supervisor.fault_reason or ""
    assert "above the 40 N limit" in reason
    robot.controller.task.fault("another problem", robot.controller.sensing.sense(robot.state()))
    assert robot.controller.supervisor.fault_reason == reason  # the first reason is kept
    robot.controller.feedback_lost()
    assert _state(robot) is State.FAULT and robot.controller.pending_retract
    robot.t += 0.5
    robot.run(3.0)
    assert _state(robot) is State.FAULT
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    assert robot.controller.counters["faults"] == 1


def test_stop_while_idle_cancels_the_autostart_and_while_done_changes_nothing() -> None:
    cell = CellController(_config())
    arm = cell.arms["rob1"]
    assert isinstance(arm, ArmCycle)
    robot = FakeRobot(arm, _robot(_config()).q)
    robot.step()  # the session's first step: a hold at the robot's pose
    cell.stop()
    assert _holds(robot, 3.0)  # past the 1 s after which autostart would have started
    assert _state(robot) is State.DONE
    assert [(t.source, t.target, t.reason) for t in arm.supervisor.take_transitions()] == [
        (State.IDLE, State.DONE, "stop requested")
    ]
    cell.stop()
    assert _holds(robot, 1.0)
    assert _state(robot) is State.DONE
    assert arm.supervisor.take_transitions() == []
    assert arm.counters["faults"] == 0
    cell.start()  # done is a resting state: a start is taken
    robot.run(0.1)
    assert _state(robot) is State.APPROACH


def _pressing_robot(depth: float, bias: np.ndarray | None = None) -> FakeRobot:
    """A fresh daemon's arm with its tool `depth` m into exp1's plane (negative: above it)."""
    config = _config(duration=20.0)
    controller = ArmCycle(config, "rob1")
    task = controller.task
    seed = np.radians([-11.6, 21.2, 31.6, 50.9, 60.4, 132.9])
    where = pin.SE3(task.R_task, task.start_point - task.normal * depth)
    solution = controller.kinematics.ik(where, seed)
    assert solution.ok
    return FakeRobot(controller, solution.q, bias=bias)


def test_a_session_that_begins_pressing_on_the_surface_retracts_first() -> None:
    """A restarted daemon finds the tool 0.1 mm into the plane (10 N at 1e5 N/m): its first
    step faults and retracts along the normal, the force is gone within 1 s, the tool ends
    at least the clearance above the plane, and no task starts until an operator acts."""
    robot = _pressing_robot(1e-4)
    first = robot.step().record
    assert first.f[2] > 5.0
    assert _state(robot) is State.RETRACT
    reason = robot.controller.supervisor.fault_reason or ""
    assert "pressing on the surface when the robot's session began" in reason
    assert np.allclose(first.q_d, first.q, atol=1e-6)  # from a hold at its own pose
    normal = robot.normal
    records = robot.run(1.0)
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    assert min(float((r.x_d - first.x) @ normal) for r in records) > -1e-9  # never into it
    robot.run(3.0)
    assert _state(robot) is State.FAULT  # autostart waits for an operator's stop
    assert float((robot.step().record.x - robot.point) @ normal) > 0.02  # the clearance
    assert robot.controller.counters["faults"] == 1


def test_a_session_that_begins_in_free_air_is_not_taken_for_a_contact() -> None:
    """30 mm above the plane with an untared sensor bias reading as 3 N of push: a force far
    from the surface is the bias, not a contact. The arm holds and the task starts as usual."""
    robot = _pressing_robot(-0.03, bias=np.array([0.0, 0.0, -3.0, 0.0, 0.0, 0.0]))
    first = robot.step().record
    assert first.f[2] > 1.0  # above the contact threshold, untared
    assert _state(robot) is State.IDLE
    robot.run(1.2)
    assert _state(robot) is State.APPROACH
    assert robot.controller.counters["faults"] == 0


def test_a_session_that_begins_near_the_surface_goes_to_the_clearance_first() -> None:
    """5 mm above the plane, within `contact_tolerance` (10 mm), no force: the tool is
    lifted to the clearance before anything else, then rests as it was (no fault), and the
    task starts as usual from there."""
    robot = _pressing_robot(-0.005)
    robot.step()
    assert _state(robot) is State.RETRACT
    transitions = robot.controller.supervisor.take_transitions()
    assert [(t.source, t.target) for t in transitions] == [(State.IDLE, State.RETRACT)]
    assert transitions[0].reason.startswith("the session began near the surface (+5.0 mm")
    robot.run(1.8)  # 25 mm at 20 mm/s and the robot's lag
    assert float((robot.step().record.x - robot.point) @ robot.normal) > 0.0199
    assert robot.controller.supervisor.fault_reason is None
    assert robot.controller.counters["faults"] == 0
    robot.run(0.2)
    assert _state(robot) is State.APPROACH  # the session has been steady for over 1 s


def test_a_new_session_during_a_retract_retracts_from_the_robots_own_pose() -> None:
    """The retract of the last session had its own origin; a new session mid-retract (the
    robot restarted where it stood) starts a retract from where the robot now is."""
    robot = _robot(_config(duration=20.0))
    robot.run(IN_TRACK_S)
    robot.controller.request_stop()
    robot.run(0.2)
    assert _state(robot) is State.RETRACT
    robot.epoch = 2
    first = robot.step().record
    assert _state(robot) is State.RETRACT
    phase = robot.controller.task.phase
    assert isinstance(phase, Retract) and np.allclose(phase.origin, first.x)
    robot.run(3.0)
    assert _state(robot) is State.FAULT
    assert "new session" in (robot.controller.supervisor.fault_reason or "")
    assert robot.controller.counters["faults"] == 1
