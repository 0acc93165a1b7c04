"""Who may become the robot: the sensor side's admission of a new EGM session."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from forceplan.adapters.egm import (
    FeedbackReceived,
    MciState,
    MotorState,
    RobotSession,
    SensorSession,
    SessionStarted,
)
from forceplan.adapters.egm.session import MAX_CANDIDATES, Address

ROBOT = ("10.0.0.2", 50000)
STRANGER = ("10.0.0.2", 50001)
Q = np.array([1.0, 0.0, 0.0, 0.0])


def _feedback(
    robot: RobotSession,
    now: float,
    *,
    motor_state: MotorState = MotorState.ON,
    mci_state: MciState = MciState.RUNNING,
) -> bytes:
    return robot.build_feedback(
        now,
        joints=np.zeros(6),
        tcp_position=[0.5, 0, 1],
        tcp_quaternion=Q,
        motor_state=motor_state,
        mci_state=mci_state,
    )


def _sensor() -> SensorSession:
    return SensorSession(admit_after=3, require_ready=True)


def _started(events: Sequence[object]) -> bool:
    return any(isinstance(event, SessionStarted) for event in events)


def test_three_plausible_feedbacks_in_a_row_open_the_session() -> None:
    robot, sensor = RobotSession(), _sensor()
    opened = [
        _started(sensor.receive_datagram(_feedback(robot, k * 0.004), ROBOT, 0.0)) for k in range(4)
    ]
    assert opened == [False, False, True, False]
    assert sensor.drops == {"admitting": 2}
    assert sensor.peer == ROBOT


def test_lone_feedbacks_never_open_a_session() -> None:
    sensor = _sensor()
    for k in range(50):
        robot = RobotSession()  # each one a fresh session: seqno 0, tm 0
        events = sensor.receive_datagram(_feedback(robot, 0.0), STRANGER, k * 0.01)
        assert not _started(events)
    assert sensor.peer is None and sensor.drops == {"admitting": 50}


def test_a_robot_that_is_not_ready_is_not_admitted() -> None:
    robot, sensor = RobotSession(), _sensor()
    for k in range(10):
        off = _feedback(robot, k * 0.004, motor_state=MotorState.OFF)
        assert not _started(sensor.receive_datagram(off, ROBOT, k * 0.004))
    error = _feedback(robot, 0.04, mci_state=MciState.ERROR)
    assert not _started(sensor.receive_datagram(error, ROBOT, 0.04))
    assert sensor.drops == {"implausible": 11}


def test_a_jump_in_the_robot_clock_restarts_the_count() -> None:
    robot, sensor = RobotSession(), _sensor()
    sensor.receive_datagram(_feedback(robot, 0.0), ROBOT, 0.0)
    sensor.receive_datagram(_feedback(robot, 0.004), ROBOT, 0.004)
    jumped = _feedback(robot, 5.0)  # tm 5 s on: not a robot's next cycle
    assert not _started(sensor.receive_datagram(jumped, ROBOT, 0.008))
    assert sensor.peer is None


def test_a_strangers_datagrams_in_between_do_not_hold_the_robot_back() -> None:
    robot, sensor = RobotSession(), _sensor()
    opened = False
    for k in range(3):
        for n in range(5):  # lone datagrams from a stranger between the robot's
            stranger = RobotSession()
            sensor.receive_datagram(_feedback(stranger, 0.0), (STRANGER[0], 40000 + n), 0.0)
        noisy = _feedback(RobotSession(), 0.0, motor_state=MotorState.OFF)
        sensor.receive_datagram(noisy, STRANGER, 0.0)  # an implausible one, too
        opened = _started(sensor.receive_datagram(_feedback(robot, k * 0.004), ROBOT, 0.0))
    assert opened
    assert sensor.peer == ROBOT


def test_admission_tracks_a_bounded_number_of_would_be_robots() -> None:
    robot, sensor = RobotSession(), _sensor()
    sensor.receive_datagram(_feedback(robot, 0.0), ROBOT, 0.0)
    for n in range(MAX_CANDIDATES):  # as many strangers as there is room for: ROBOT evicted
        address: Address = (STRANGER[0], 40000 + n)
        sensor.receive_datagram(_feedback(RobotSession(), 0.0), address, 0.0)
    assert len(sensor._candidates) == MAX_CANDIDATES
    events = sensor.receive_datagram(_feedback(robot, 0.004), ROBOT, 0.004)
    assert not any(isinstance(event, FeedbackReceived) for event in events)
    assert sensor.drops["admitting"] == MAX_CANDIDATES + 2  # the robot starts counting again
