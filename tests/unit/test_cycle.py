"""The arm cycle against an in-memory robot: phases, force tracking and safety reactions."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from forceplan.service.config import ExperimentConfig, load_experiment
from forceplan.service.core.cycle import ArmCycle
from forceplan.service.core.robot import RobotMode
from forceplan.service.core.supervisor import State

from .fake_robot import FakeRobot

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "exp1_rigid_circle.toml"


def _config(duration: float = 8.0) -> ExperimentConfig:
    config = load_experiment(CONFIG)
    task = config.task.model_copy(update={"duration": duration})
    return config.model_copy(update={"task": task})


def _robot(config: ExperimentConfig, **kwargs: object) -> FakeRobot:
    controller = ArmCycle(config, "rob1")
    task = controller.task
    start = task.start_point + task.normal * 0.03
    seed = np.radians([-11.6, 21.2, 31.6, 50.9, 60.4, 132.9])
    solution = controller.kinematics.ik(pin.SE3(task.R_task, start), seed)
    assert solution.ok
    return FakeRobot(controller, solution.q, **kwargs)  # type: ignore[arg-type]


def _state(robot: FakeRobot) -> State:
    return robot.controller.supervisor.state


def _states(robot: FakeRobot) -> list[tuple[State, State]]:
    return [(t.source, t.target) for t in robot.controller.supervisor.take_transitions()]


def test_full_task_goes_through_every_phase_and_tracks_force() -> None:
    robot = _robot(_config(), bias=np.array([1.5, -0.8, 2.0, 0.05, -0.02, 0.01]))
    outputs = robot.run(30.0)
    assert _states(robot) == [
        (State.IDLE, State.APPROACH),
        (State.APPROACH, State.CONTACT),
        (State.CONTACT, State.TRACK),
        (State.TRACK, State.RETRACT),
        (State.RETRACT, State.DONE),
    ]
    track = [o for o in outputs if o.state is State.TRACK]
    assert 1500 < len(track) < 2100  # 8 s of task at 250 Hz
    late = [o for o in track if o.t > track[0].t + 4.0]
    force_error = np.array([o.e_f[2] for o in late])
    assert np.max(np.abs(force_error)) < 0.5  # the bias was tared away
    position_error = np.array([np.linalg.norm(o.x - o.x_0) for o in late])
    assert np.max(position_error) < 1.0e-3
    # After the retract the tool is off the surface and the force is gone.
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    assert abs(outputs[-1].f[2]) < 0.2


def test_force_law_holds_the_outer_rate() -> None:
    robot = _robot(_config())
    outputs = robot.run(2.0)
    outer = [o.outer for o in outputs]
    assert sum(outer) == len(outer) // 10  # 25 Hz of 250 Hz
    changes = [
        i for i in range(1, len(outputs)) if not np.array_equal(outputs[i].q_d, outputs[i - 1].q_d)
    ]
    assert all(outputs[i].outer for i in changes)  # the target is held between outer steps


def test_force_above_the_limit_retracts_then_faults() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    assert robot.controller.supervisor.state is State.TRACK
    robot.controller.task.forces.override = 80.0  # beyond max_force = 40 N
    robot.run(6.0)
    transitions = _states(robot)
    assert (State.TRACK, State.RETRACT) in transitions
    assert transitions[-1] == (State.RETRACT, State.FAULT)
    assert "above the 40 N limit" in (robot.controller.supervisor.fault_reason or "")
    assert np.linalg.norm(robot.contact_force_world()) == 0.0


def test_lost_force_signal_in_contact_retracts_and_faults() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    robot.force_valid = False
    robot.run(5.0)
    assert robot.controller.supervisor.state is State.FAULT
    # The robot's state names no problem of its own, so the reason is the bare watchdog's.
    assert robot.controller.supervisor.fault_reason == "force signal lost or stale"
    assert robot.controller.counters["force_missing"] > 0


def test_no_surface_means_fault_after_the_allowed_travel() -> None:
    robot = _robot(_config())
    robot.surface_present = False
    robot.run(40.0)
    assert robot.controller.supervisor.state is State.FAULT
    assert "no contact" in (robot.controller.supervisor.fault_reason or "")


def test_motors_off_faults_and_holds_the_measured_pose() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    robot.motors_on = False
    outputs = robot.run(1.0)
    assert robot.controller.supervisor.state is State.FAULT
    assert "motors off" in (robot.controller.supervisor.fault_reason or "")
    # No motion until an operator reset: the target is the pose the robot stopped at.
    assert all(np.array_equal(o.q_d, outputs[0].q_d) for o in outputs)
    assert np.allclose(outputs[0].q_d, robot.q)
    robot.motors_on = True
    later = robot.run(1.0)
    assert all(np.array_equal(o.q_d, outputs[0].q_d) for o in later)


def test_mci_error_faults_without_a_retract() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    robot.mode = RobotMode.ERROR
    robot.run(0.1)
    assert _state(robot) is State.FAULT
    assert "MCI" in (robot.controller.supervisor.fault_reason or "")
    assert (State.TRACK, State.FAULT) in _states(robot)


def test_pause_freezes_the_task_clock() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    controller = robot.controller
    before = controller.task_time
    controller.task.paused = True
    robot.run(2.0)
    assert controller.task_time == pytest.approx(before, abs=0.05)
    controller.task.paused = False
    robot.run(1.0)
    assert controller.task_time == pytest.approx(before + 1.0, abs=0.1)


def test_a_new_robot_session_mid_task_retracts_from_where_the_robot_is() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    assert robot.controller.supervisor.state is State.TRACK
    assert robot.controller.counters["robot_sessions"] == 0  # the first is not a restart
    robot.epoch = 2  # the robot restarted its session
    first = robot.step().record
    assert np.allclose(first.q_d, first.q, atol=1e-6)  # a hold at its own measured pose
    assert _state(robot) is State.RETRACT
    assert "new session" in (robot.controller.supervisor.fault_reason or "")
    outputs = robot.run(3.0)
    assert all(b.t > a.t for a, b in itertools.pairwise(outputs))
    assert _state(robot) is State.FAULT
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    assert robot.controller.counters["robot_sessions"] == 1
    robot.epoch = 3
    robot.step()
    assert robot.controller.counters["robot_sessions"] == 2


def test_feedback_lost_in_contact_retracts_first_when_it_returns() -> None:
    robot = _robot(_config(duration=20.0))
    robot.run(12.0)
    pressing = robot.contact_force_world()
    assert np.linalg.norm(pressing) > 3.0
    robot.controller.feedback_lost()  # the daemon's watchdog
    assert _state(robot) is State.FAULT
    robot.t += 2.0  # the robot was frozen; it comes back where it was
    back = robot.step().record
    assert back.state is State.RETRACT
    robot.run(0.5)
    assert np.linalg.norm(robot.contact_force_world()) < 0.5  # below the contact threshold
    robot.run(2.0)
    assert _state(robot) is State.FAULT
    assert "feedback lost" in (robot.controller.supervisor.fault_reason or "")


def test_a_noisy_force_signal_faults_before_the_descent() -> None:
    robot = _robot(_config(), force_noise=20.0)
    robot.run(10.0)
    assert _state(robot) is State.FAULT
    assert "too noisy" in (robot.controller.supervisor.fault_reason or "")
    assert np.linalg.norm(robot.contact_force_world()) == 0.0


def test_contact_claimed_far_from_the_nominal_surface_faults() -> None:
    robot = _robot(_config())
    robot.point = robot.point + robot.normal * 0.015  # the real surface is 15 mm higher
    robot.run(20.0)
    assert _state(robot) is State.FAULT
    assert "above the nominal surface" in (robot.controller.supervisor.fault_reason or "")
    assert np.linalg.norm(robot.contact_force_world()) == 0.0


def test_force_limit_is_checked_on_every_robot_cycle() -> None:
    robot = _robot(_config(duration=30.0))
    robot.run(12.0)
    robot.controller.task.forces.override = 80.0
    for _ in range(5000):
        out = robot.step().record
        if out.f[2] > 40.0:  # the first cycle above the limit...
            assert out.state is State.RETRACT  # ...is the cycle that retracts
            break
    else:
        pytest.fail("the force never passed the limit")


def test_stop_during_a_retract_lets_it_finish() -> None:
    robot = _robot(_config(duration=4.0))
    robot.run(12.0)  # the task has ended: retracting
    while _state(robot) is State.TRACK:
        robot.run(0.1)
    assert _state(robot) is State.RETRACT
    robot.controller.request_stop()
    robot.run(0.2)
    assert _state(robot) is State.RETRACT  # not cut short
    robot.run(3.0)
    assert _state(robot) is State.DONE
    assert np.linalg.norm(robot.contact_force_world()) == 0.0


def test_contact_stops_the_descent_on_the_robot_cycle_it_is_detected() -> None:
    """Contact is an event: the reference restarts at the measured TCP (a hold) on the very
    robot cycle that detects it, not at the next outer step (up to 9 cycles = 36 ms later:
    0.14 mm more descent at 4 mm/s, 14 N more at 1e5 N/m)."""
    robot = _robot(_config())
    records = robot.run(12.0)
    touch = next(i for i, r in enumerate(records) if r.state is State.CONTACT)
    assert not records[touch].outer  # this run detects contact between outer steps
    assert not np.array_equal(records[touch].q_d, records[touch - 1].q_d)
