"""The operator's commands on the cell controller, against an in-memory robot (robot time).

Each command is checked by `CellController` and changes nothing when refused; an accepted one
acts at the arm's next outer step, with the phase rules of README "The task and its safety".
"""

from __future__ import annotations

import numpy as np
import pytest

from forceplan.service.config import ExperimentConfig
from forceplan.service.core.cycle import ArmCycle, CellController, CommandRefused
from forceplan.service.core.supervisor import State

from .fake_robot import FakeRobot
from .test_cycle import _config, _robot

# exp1 with a 20 s task: approach and settle take ≈ 6.9 s (test_daemon's recording), so the arm
# tracks at 12 s and the task has 13 s left.
IN_TRACK_S = 12.0


def _cell(config: ExperimentConfig) -> tuple[CellController, FakeRobot]:
    """A one-arm cell whose arm is driven by a FakeRobot at the usual start pose."""
    cell = CellController(config)
    arm = cell.arms["rob1"]
    assert isinstance(arm, ArmCycle)
    return cell, FakeRobot(arm, _robot(config).q)


def _arm(cell: CellController) -> ArmCycle:
    arm = cell.arms["rob1"]
    assert isinstance(arm, ArmCycle)
    return arm


def _state(arm: ArmCycle) -> State:
    return arm.state  # a call, so that mypy does not narrow the state across steps


def _tracking() -> tuple[CellController, FakeRobot, ArmCycle]:
    cell, robot = _cell(_config(duration=20.0))
    robot.run(IN_TRACK_S)
    arm = _arm(cell)
    assert _state(arm) is State.TRACK
    arm.supervisor.take_transitions()
    return cell, robot, arm


def test_stop_in_track_retracts_first_then_is_done() -> None:
    """Stop is a request taken at the next outer step (≤ 10 robot cycles at 25 Hz): the arm in
    contact retracts off the surface, and only then is it done, never done while pressing."""
    cell, robot, arm = _tracking()
    cell.stop()
    assert _state(arm) is State.TRACK  # not cut short to done while pressing
    robot.run(0.04)
    assert _state(arm) is State.RETRACT
    robot.run(3.0)
    assert _state(arm) is State.DONE
    transitions = [(t.source, t.target, t.reason) for t in arm.supervisor.take_transitions()]
    assert transitions == [
        (State.TRACK, State.RETRACT, "stop requested"),
        (State.RETRACT, State.DONE, "retracted"),
    ]
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
    cell.start()  # a stop taken is spent: it does not block the next start
    robot.run(0.1)
    assert _state(arm) is State.APPROACH


def test_stop_acknowledges_a_fault_and_a_start_clears_its_reason() -> None:
    """A fault (here motors off, no retract) stays until stop: stop makes it done at once with
    the reason recorded at the arm's last robot time; the next start clears the fault reason."""
    cell, robot, arm = _tracking()
    robot.motors_on = False
    robot.run(0.1)
    assert _state(arm) is State.FAULT
    robot.motors_on = True
    with pytest.raises(CommandRefused, match=r"rob1 is faulted \(robot reports motors off"):
        cell.start()
    arm.supervisor.take_transitions()
    cell.stop()
    assert _state(arm) is State.DONE
    [ack] = arm.supervisor.take_transitions()
    assert (ack.source, ack.target, ack.reason) == (
        State.FAULT,
        State.DONE,
        "fault acknowledged by stop",
    )
    assert ack.t == arm.last_t
    cell.start()
    robot.run(0.1)
    assert _state(arm) is State.APPROACH
    assert arm.supervisor.fault_reason is None
    cell.feedback_lost()  # a second fault of this arm's life
    assert arm.counters["faults"] == 2


def test_start_waits_for_the_operator_when_autostart_is_off() -> None:
    """A loaded task never starts by itself: idle until `start`, which acts at the next outer
    step once the robot's session has been heard for 1 s (cycle.SESSION_SETTLE_S)."""
    config = _config()
    config = config.model_copy(update={"task": config.task.model_copy(update={"autostart": False})})
    cell, robot = _cell(config)
    robot.run(2.0)
    assert _state(_arm(cell)) is State.IDLE
    cell.start()
    robot.run(0.04)
    assert _state(_arm(cell)) is State.APPROACH


def test_start_is_refused_while_busy() -> None:
    cell, robot, arm = _tracking()
    with pytest.raises(CommandRefused) as info:
        cell.start()
    assert info.value.reason == str(info.value) == "rob1 is busy (track)"
    assert _state(arm) is State.TRACK
    record = robot.step().record
    assert arm.normal_force == record.f[2] > 1.0  # what status() reports: this cycle's F_n


def test_after_a_silence_a_start_waits_for_a_second_of_steady_feedback() -> None:
    """cycle.SESSION_SETTLE_S = 1 s: a start is taken only once the robot has been heard
    steadily for 1 s of robot time, also after the feedback was lost at rest."""
    config = _config()
    config = config.model_copy(update={"task": config.task.model_copy(update={"autostart": False})})
    cell, robot = _cell(config)
    robot.run(2.0)
    cell.feedback_lost()  # idle: nothing to fault
    assert _state(_arm(cell)) is State.IDLE
    robot.t += 0.5
    cell.start()
    robot.run(0.6)
    assert _state(_arm(cell)) is State.IDLE  # heard again for 0.6 s only
    robot.run(0.6)
    assert _state(_arm(cell)) is State.APPROACH


def test_pause_and_resume_through_the_cell() -> None:
    """Pause freezes the task clock τ (x_0(τ), F_d(τ) hold); resume lets it run on: 2 s paused
    leave τ where it was, 1 s resumed adds 1 s (± one outer step)."""
    cell, robot, arm = _tracking()
    before = arm.task_time
    cell.pause()
    assert arm.paused is True
    robot.run(2.0)
    assert arm.task_time == pytest.approx(before, abs=0.05)
    cell.resume()
    assert arm.paused is False
    robot.run(1.0)
    assert arm.task_time == pytest.approx(before + 1.0, abs=0.1)


def test_pause_and_resume_refusals_say_why() -> None:
    """The reason is what an operator reads (the zenoh reply carries `reason`)."""
    cell, _ = _cell(_config())
    with pytest.raises(CommandRefused) as info:
        cell.pause()
    assert info.value.reason == "nothing to pause: no arm is in a task"
    with pytest.raises(CommandRefused) as info:
        cell.resume()
    assert info.value.reason == "not paused"


def test_tare_is_taken_at_rest_and_refused_in_a_retract() -> None:
    cell, _ = _cell(_config())
    arm = _arm(cell)
    cell.tare()  # idle: accepted
    arm.supervisor.go(State.RETRACT, "test", 0.0)
    with pytest.raises(CommandRefused, match=r"rob1 may be in contact \(retract\)"):
        cell.tare()


def test_feedback_lost_in_a_retract_still_owes_the_retract() -> None:
    """A retract cut by silence may have left the tool on the surface: the retract is owed
    and runs first when feedback returns, then the arm faults; one fault is counted."""
    cell, robot, arm = _tracking()
    cell.stop()
    robot.run(0.05)
    assert _state(arm) is State.RETRACT
    cell.feedback_lost()
    assert _state(arm) is State.FAULT and arm.pending_retract
    robot.t += 0.5  # the robot was frozen
    robot.step()
    assert _state(arm) is State.RETRACT
    robot.run(3.0)
    assert _state(arm) is State.FAULT
    assert arm.counters["faults"] == 1
    assert np.linalg.norm(robot.contact_force_world()) == 0.0
