"""Sans-I/O EGM sessions driven against each other with a virtual ``now``."""

from __future__ import annotations

import numpy as np

from forceplan.adapters.egm import (
    CommandReceived,
    Dropped,
    Duplicate,
    EgmEvent,
    FeedbackReceived,
    Reordered,
    RobotSession,
    SensorSession,
    SequenceGap,
    SessionLost,
    SessionStarted,
    Stale,
    decode_sensor,
)
from tests.assertions import assert_close

ROBOT = ("10.0.0.2", 50000)
OTHER = ("10.0.0.9", 50001)
SENSOR = ("10.0.0.1", 6511)
Q = np.array([1.0, 0.0, 0.0, 0.0])


def feedback(robot: RobotSession, now: float, j0: float = 0.0) -> bytes:
    return robot.build_feedback(
        now, joints=np.array([j0, 0, 0, 0, 0, 0]), tcp_position=[0.5, 0, 1], tcp_quaternion=Q
    )


def kinds(events: list[EgmEvent]) -> list[type]:
    return [type(e) for e in events]


def test_first_feedback_starts_session_then_in_order() -> None:
    robot, sensor = RobotSession(), SensorSession()
    ev = sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 0.0)
    assert kinds(ev) == [SessionStarted, FeedbackReceived]
    assert isinstance(ev[0], SessionStarted) and ev[0].reason == "first" and ev[0].seqno == 0
    assert sensor.peer == ROBOT
    for k in range(1, 5):
        ev = sensor.receive_datagram(feedback(robot, k * 0.004), ROBOT, k * 0.004 + 0.001)
        assert kinds(ev) == [FeedbackReceived]
        assert isinstance(ev[0], FeedbackReceived)
        assert ev[0].feedback.seqno == k and ev[0].feedback.time_ms == 4 * k
    assert sensor.accepted == 5 and not sensor.drops


def test_gap_duplicate_reordered() -> None:
    robot, sensor = RobotSession(), SensorSession()
    pkts = [feedback(robot, k * 0.004) for k in range(6)]
    sensor.receive_datagram(pkts[0], ROBOT, 0.0)
    ev = sensor.receive_datagram(pkts[3], ROBOT, 0.012)
    assert kinds(ev) == [SequenceGap, FeedbackReceived]
    assert ev[0] == SequenceGap(missing=2, expected=1, got=3)
    assert kinds(sensor.receive_datagram(pkts[3], ROBOT, 0.013)) == [Duplicate]
    ev = sensor.receive_datagram(pkts[1], ROBOT, 0.014)
    assert ev == [Reordered(seqno=1, newest=3)]
    assert sensor.latest_feedback is not None and sensor.latest_feedback.seqno == 3  # newest wins
    assert kinds(sensor.receive_datagram(pkts[4], ROBOT, 0.016)) == [FeedbackReceived]
    assert sensor.drops == {"duplicate": 1, "reordered": 1}


def test_robot_restart_is_new_session_and_resets_command_seqno() -> None:
    robot, sensor = RobotSession(), SensorSession()
    for k in range(10):
        sensor.receive_datagram(feedback(robot, k * 0.004), ROBOT, k * 0.004)
    assert decode_sensor(sensor.build_command(0.04, joints=np.zeros(6))).seqno == 0
    assert decode_sensor(sensor.build_command(0.044, joints=np.zeros(6))).seqno == 1
    robot.restart()
    ev = sensor.receive_datagram(feedback(robot, 1.0), ROBOT, 1.0)
    assert kinds(ev) == [SessionStarted, FeedbackReceived]
    assert isinstance(ev[0], SessionStarted) and ev[0].reason == "restart"
    cmd = decode_sensor(sensor.build_command(1.25, joints=np.zeros(6)))
    assert cmd.seqno == 0 and cmd.time_ms == 250
    assert sensor.sessions == 2


def test_big_backward_jump_is_restart() -> None:
    sensor = SensorSession(reorder_window=8)
    robot = RobotSession()
    for k in range(100):
        sensor.receive_datagram(feedback(robot, k * 0.004), ROBOT, k * 0.004)
    robot2 = RobotSession()
    for _ in range(50):
        feedback(robot2, 0.0)  # robot2 is at seqno 50: 49 back from 99 > window
    ev = sensor.receive_datagram(feedback(robot2, 0.5), ROBOT, 0.5)
    assert isinstance(ev[0], SessionStarted) and ev[0].reason == "restart"


def test_seqno_wraps_around_uint32() -> None:
    sensor, robot = SensorSession(), RobotSession()
    robot._seqno = 2**32 - 1  # test hook: jump to the end of the uint32 range
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 0.0)
    ev = sensor.receive_datagram(feedback(robot, 0.004), ROBOT, 0.004)
    assert kinds(ev) == [FeedbackReceived]
    assert isinstance(ev[0], FeedbackReceived) and ev[0].feedback.seqno == 0


def test_foreign_peer_dropped_while_session_up_then_taken_over_after_timeout() -> None:
    robot, intruder, sensor = RobotSession(), RobotSession(), SensorSession(session_timeout=0.5)
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 0.0)
    ev = sensor.receive_datagram(feedback(intruder, 0.1), OTHER, 0.1)
    assert kinds(ev) == [Dropped] and isinstance(ev[0], Dropped)
    assert ev[0].reason == "foreign_peer" and ev[0].addr == OTHER
    assert sensor.peer == ROBOT
    ev = sensor.receive_datagram(b"garbage", OTHER, 0.2)
    assert isinstance(ev[0], Dropped) and ev[0].reason == "foreign_peer"  # not even decoded
    # the robot goes silent; after session_timeout another robot may take over
    ev = sensor.receive_datagram(feedback(intruder, 0.7), OTHER, 0.7)
    assert isinstance(ev[0], SessionStarted) and ev[0].reason == "new_peer"
    assert sensor.peer == OTHER
    assert sensor.drops["foreign_peer"] == 2


def test_garbage_from_peer_is_dropped_and_counted() -> None:
    robot, sensor = RobotSession(), SensorSession()
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 0.0)
    for data, why in [
        (b"", "truncated"),
        (b"\x00\x00", "not_protobuf"),
        (b"x" * 5000, "oversized"),
    ]:
        ev = sensor.receive_datagram(data, ROBOT, 0.001)
        assert isinstance(ev[0], Dropped) and ev[0].reason == why
    assert sensor.drops == {"truncated": 1, "not_protobuf": 1, "oversized": 1}
    assert kinds(sensor.receive_datagram(feedback(robot, 0.004), ROBOT, 0.004)) == [
        FeedbackReceived
    ]


def test_stale_by_robot_tm() -> None:
    sensor = SensorSession(stale_tm_ms=100)
    robot = RobotSession()
    late = feedback(robot, 0.0)  # seqno 0, tm 0
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 0.0)  # seqno 1 tm 0
    robot._seqno = 2  # fine: in order by seqno
    sensor.receive_datagram(feedback(robot, 1.0), ROBOT, 1.0)  # seqno 2 tm 1000
    # seqno 3 but tm far behind the newest tm
    robot2 = RobotSession()
    robot2._seqno = 3
    ev = sensor.receive_datagram(feedback(robot2, 0.0), ROBOT, 1.004)
    assert len(ev) == 1 and isinstance(ev[0], Stale) and ev[0].age_ms == 1000
    del late


def test_stale_by_max_age_with_latency_estimate() -> None:
    sensor = SensorSession(max_age=0.05)
    robot = RobotSession()
    # robot clock is 100 s ahead of ours; latency 1 ms
    for k in range(10):
        t = k * 0.004
        sensor.receive_datagram(feedback(robot, 100 + t), ROBOT, t + 0.001)
    # next datagram delivered 80 ms late
    ev = sensor.receive_datagram(feedback(robot, 100.04), ROBOT, 0.04 + 0.081)
    assert kinds(ev) == [Stale]
    assert isinstance(ev[0], Stale) and 75 < ev[0].age_ms < 85
    # one delivered 20 ms late is fine
    ev = sensor.receive_datagram(feedback(robot, 100.2), ROBOT, 0.2 + 0.021)
    assert FeedbackReceived in kinds(ev)


def test_session_timer_reports_lost_once() -> None:
    robot, sensor = RobotSession(), SensorSession(session_timeout=0.5)
    assert sensor.get_timer() is None
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 1.0)
    assert sensor.get_timer() == 1.5
    assert sensor.handle_timer(1.2) == []
    ev = sensor.handle_timer(1.6)
    assert len(ev) == 1 and isinstance(ev[0], SessionLost) and ev[0].addr == ROBOT
    assert sensor.handle_timer(2.0) == [] and sensor.get_timer() is None
    assert not sensor.is_active(2.0)


def test_command_seqno_and_tm() -> None:
    robot, sensor = RobotSession(), SensorSession()
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 10.0)
    cmds = [
        decode_sensor(sensor.build_command(10.0 + k * 0.004, joints=np.zeros(6))) for k in range(4)
    ]
    assert [c.seqno for c in cmds] == [0, 1, 2, 3]
    assert [c.time_ms for c in cmds] == [0, 4, 8, 12]


def test_robot_keeps_newest_command() -> None:
    robot, sensor = RobotSession(), SensorSession()
    sensor.receive_datagram(feedback(robot, 0.0), ROBOT, 0.0)
    c0 = sensor.build_command(0.0, joints=np.full(6, 0.1))
    c1 = sensor.build_command(0.004, joints=np.full(6, 0.2))
    c2 = sensor.build_command(0.008, joints=np.full(6, 0.3))
    ev = robot.receive_datagram(c0, SENSOR, 0.001)
    assert kinds(ev) == [SessionStarted, CommandReceived]
    assert kinds(robot.receive_datagram(c2, SENSOR, 0.009)) == [SequenceGap, CommandReceived]
    assert robot.receive_datagram(c1, SENSOR, 0.010) == [Reordered(seqno=1, newest=2)]
    assert robot.latest_command is not None and robot.latest_command.joints is not None
    assert_close(robot.latest_command.joints, 0.3)
    assert robot.last_command_at == 0.009
    assert robot.drops == {"reordered": 1}


def test_robot_accepts_clients_without_seqno() -> None:
    """abb-robot-client style senders may repeat seqno; the newest arrival wins."""
    robot = RobotSession()
    from forceplan.adapters.egm import egm_pb2 as pb

    for k in range(3):
        m = pb.EgmSensor()
        m.header.mtype = pb.EgmHeader.MSGTYPE_CORRECTION
        m.planned.joints.joints.extend([float(k)] * 6)
        ev = robot.receive_datagram(m.SerializeToString(), SENSOR, k * 0.004)
        assert CommandReceived in kinds(ev)
    assert robot.latest_command is not None and robot.latest_command.joints is not None
    assert robot.latest_command.joints[0] == np.deg2rad(2.0)


def test_robot_restart_and_foreign_sensor() -> None:
    robot = RobotSession(sensor_addr=SENSOR)
    assert robot.seqno == 0
    feedback(robot, 0.0)
    feedback(robot, 0.004)
    assert robot.seqno == 2
    sensor = SensorSession()
    cmd = sensor.build_command(0.0, joints=np.zeros(6))
    assert isinstance(robot.receive_datagram(cmd, OTHER, 0.0)[0], Dropped)
    assert CommandReceived in kinds(robot.receive_datagram(cmd, SENSOR, 0.0))
    robot.restart()
    assert robot.seqno == 0 and robot.latest_command is None and robot.last_command_at is None
    assert decode_sensor(cmd).seqno == 0


def test_nothing_raises_into_caller() -> None:
    sensor, robot = SensorSession(), RobotSession()
    for data in [b"", b"\xff" * 10, "not bytes", None, 12]:
        assert isinstance(sensor.receive_datagram(data, ROBOT, 0.0)[0], Dropped)  # type: ignore[arg-type]
        assert isinstance(robot.receive_datagram(data, SENSOR, 0.0)[0], Dropped)  # type: ignore[arg-type]
