"""EGM codec: SI round trips, unit conversion with hand numbers, one test per bad-input reason."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceplan.adapters.egm import (
    MAX_DATAGRAM,
    EgmDecodeError,
    MciState,
    MotorState,
    RapidState,
    RobotFeedback,
    SensorCommand,
    decode_robot,
    decode_sensor,
    encode_robot,
    encode_sensor,
)
from forceplan.adapters.egm import egm_pb2 as pb
from tests.assertions import assert_close

JOINTS = np.array([0.0, math.pi / 2, -0.3, 0.1, -math.pi / 4, 2.0])
Q = np.array([math.cos(0.2), 0.0, math.sin(0.2), 0.0])


def full_feedback() -> RobotFeedback:
    return RobotFeedback(
        seqno=41,
        time_ms=123456,
        joints=JOINTS,
        tcp_position=np.array([0.5, -0.25, 1.125]),
        tcp_quaternion=Q,
        planned_joints=JOINTS + 0.01,
        planned_position=np.array([0.5, -0.25, 1.0]),
        planned_quaternion=np.array([1.0, 0.0, 0.0, 0.0]),
        clock_s=1_700_000_000.25,
        motor_state=MotorState.ON,
        mci_state=MciState.RUNNING,
        rapid_state=RapidState.RUNNING,
        mci_convergence_met=False,
        measured_force=np.array([1.0, -2.0, 10.5, 0.1, 0.2, -0.3]),
        fc_active=True,
        utilization_rate=37.5,
        move_index=7,
        collision_triggered=False,
        test_signals=np.array([1.0, 2.0, 3.0]),
        collision_quota=np.array([0.1, 0.2]),
        rapid_dnum=np.arange(40.0),
        rapid_digital=True,
    )


def full_command() -> SensorCommand:
    return SensorCommand(
        seqno=9,
        time_ms=36,
        joints=JOINTS,
        position=np.array([0.5, 0.0, 0.8]),
        quaternion=Q,
        joint_speeds=np.full(6, 0.5),
        cartesian_speeds=np.array([0.1, 0.0, -0.05, 0.0, math.pi / 2, 0.0]),
        rapid_dnum=np.array([1.5, 2.5]),
        rapid_digital=False,
    )


def reason(fn: object, data: bytes) -> str:
    assert callable(fn)
    with pytest.raises(EgmDecodeError) as info:
        fn(data)
    return info.value.reason


# --------------------------------------------------------------------------- round trips


def test_robot_round_trip() -> None:
    fb = full_feedback()
    out = decode_robot(encode_robot(fb))
    assert (out.seqno, out.time_ms) == (41, 123456)
    for name in (
        "joints",
        "tcp_position",
        "tcp_quaternion",
        "planned_joints",
        "planned_position",
        "planned_quaternion",
        "measured_force",
        "test_signals",
        "collision_quota",
        "rapid_dnum",
    ):
        assert_close(getattr(out, name), getattr(fb, name), atol=1e-12, err_msg=name)
    assert out.clock_s == pytest.approx(fb.clock_s, abs=1e-6)
    assert out.motor_state is MotorState.ON
    assert out.mci_state is MciState.RUNNING
    assert out.rapid_state is RapidState.RUNNING
    assert out.mci_convergence_met is False
    assert out.fc_active is True
    assert out.utilization_rate == 37.5
    assert out.move_index == 7
    assert out.collision_triggered is False
    assert out.rapid_digital is True


def test_robot_minimal_round_trip_leaves_optionals_none() -> None:
    out = decode_robot(encode_robot(RobotFeedback(seqno=0, time_ms=None, joints=np.zeros(6))))
    assert out.time_ms is None and out.tcp_position is None and out.measured_force is None
    assert out.fc_active is None and out.clock_s is None and out.test_signals is None


def test_sensor_round_trip() -> None:
    cmd = full_command()
    out = decode_sensor(encode_sensor(cmd))
    assert (out.seqno, out.time_ms, out.rapid_digital) == (9, 36, False)
    for name in (
        "joints",
        "position",
        "quaternion",
        "joint_speeds",
        "cartesian_speeds",
        "rapid_dnum",
    ):
        assert_close(getattr(out, name), getattr(cmd, name), atol=1e-12, err_msg=name)


def test_decoded_arrays_are_read_only() -> None:
    out = decode_robot(encode_robot(full_feedback()))
    with pytest.raises(ValueError):
        out.joints[0] = 1.0


# --------------------------------------------------------------------------- units by hand


def test_units_on_the_wire_robot() -> None:
    fb = RobotFeedback(
        seqno=1,
        time_ms=4,
        joints=np.array([math.pi / 2, 0, 0, 0, 0, -math.pi]),
        tcp_position=np.array([0.5, 0.0, -1.0]),
        tcp_quaternion=np.array([0.0, 1.0, 0.0, 0.0]),
        clock_s=10.5,
    )
    m = pb.EgmRobot()
    m.ParseFromString(encode_robot(fb))
    assert m.header.mtype == pb.EgmHeader.MSGTYPE_DATA
    assert list(m.feedBack.joints.joints) == pytest.approx([90, 0, 0, 0, 0, -180])
    p = m.feedBack.cartesian.pos
    assert (p.x, p.y, p.z) == pytest.approx((500.0, 0.0, -1000.0))
    o = m.feedBack.cartesian.orient
    assert (o.u0, o.u1, o.u2, o.u3) == (0.0, 1.0, 0.0, 0.0)  # u0 = w
    assert (m.feedBack.time.sec, m.feedBack.time.usec) == (10, 500000)


def test_units_on_the_wire_sensor() -> None:
    cmd = SensorCommand(
        seqno=3,
        joints=np.array([math.pi / 2, 0, 0, 0, 0, 0]),
        position=np.array([0.5, 0.001, 0.0]),
        quaternion=np.array([1.0, 0.0, 0.0, 0.0]),
        joint_speeds=np.array([math.pi, 0, 0, 0, 0, 0]),
        cartesian_speeds=np.array([0.5, 0, 0, math.pi / 2, 0, 0]),
    )
    m = pb.EgmSensor()
    m.ParseFromString(encode_sensor(cmd))
    assert m.header.mtype == pb.EgmHeader.MSGTYPE_CORRECTION
    assert m.header.seqno == 3 and not m.header.HasField("tm")
    assert m.planned.joints.joints[0] == pytest.approx(90.0)
    assert m.planned.cartesian.pos.x == pytest.approx(500.0)
    assert m.planned.cartesian.pos.y == pytest.approx(1.0)
    assert m.planned.cartesian.orient.u0 == 1.0
    assert m.speedRef.joints.joints[0] == pytest.approx(180.0)
    assert list(m.speedRef.cartesians.value) == pytest.approx([500, 0, 0, 90, 0, 0])


def test_units_from_the_wire_abb_robot_client_style() -> None:
    """Like abb-robot-client: mtype CORRECTION, joints in degrees, no tm."""
    m = pb.EgmSensor()
    m.header.mtype = pb.EgmHeader.MSGTYPE_CORRECTION
    m.header.seqno = 12
    m.planned.joints.joints.extend([90.0, -45.0, 0, 0, 0, 180.0])
    cmd = decode_sensor(m.SerializeToString())
    assert cmd.time_ms is None and cmd.seqno == 12
    assert cmd.joints is not None
    assert_close(cmd.joints, [math.pi / 2, -math.pi / 4, 0, 0, 0, math.pi])


def test_euler_wins_over_quaternion_in_sensor_pose() -> None:
    m = pb.EgmSensor()
    m.planned.cartesian.pos.x, m.planned.cartesian.pos.y, m.planned.cartesian.pos.z = 1, 2, 3
    o = m.planned.cartesian.orient
    o.u0, o.u1, o.u2, o.u3 = 1, 0, 0, 0
    e = m.planned.cartesian.euler
    e.x, e.y, e.z = 0.0, 0.0, 90.0  # rotation about z by 90°
    cmd = decode_sensor(m.SerializeToString())
    assert cmd.quaternion is not None
    assert_close(cmd.quaternion, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)], atol=1e-12)
    assert_close(cmd.position, [0.001, 0.002, 0.003])


def test_near_unit_quaternion_is_normalised() -> None:
    m = pb.EgmSensor()
    o = m.planned.cartesian.orient
    o.u0, o.u1, o.u2, o.u3 = 1.004, 0, 0, 0
    m.planned.cartesian.pos.x = m.planned.cartesian.pos.y = m.planned.cartesian.pos.z = 0
    cmd = decode_sensor(m.SerializeToString())
    assert cmd.quaternion is not None
    assert_close(cmd.quaternion, [1, 0, 0, 0])


def test_absent_header_is_accepted_for_sensor() -> None:
    m = pb.EgmSensor()
    m.planned.joints.joints.extend([0.0] * 6)
    cmd = decode_sensor(m.SerializeToString())
    assert cmd.seqno == 0 and cmd.time_ms is None


def test_empty_vector_is_none() -> None:
    m = pb.EgmSensor()
    m.planned.joints.SetInParent()
    assert decode_sensor(m.SerializeToString()).joints is None


# --------------------------------------------------------------------------- bad inputs


def robot_msg() -> pb.EgmRobot:
    m = pb.EgmRobot()
    m.ParseFromString(encode_robot(full_feedback()))
    return m


def test_empty_is_truncated() -> None:
    assert reason(decode_robot, b"") == "truncated"
    assert reason(decode_sensor, b"") == "truncated"


def test_cut_datagram_is_truncated() -> None:
    data = encode_robot(full_feedback())
    assert reason(decode_robot, data[: len(data) // 2]) == "truncated"


def test_oversized() -> None:
    assert reason(decode_robot, b"\x00" * (MAX_DATAGRAM + 1)) == "oversized"


def test_garbage_is_not_protobuf() -> None:
    assert reason(decode_robot, b"\x00\x00\x00") == "not_protobuf"
    assert reason(decode_sensor, b"\x07hello") == "not_protobuf"


def test_not_bytes() -> None:
    assert reason(decode_robot, "text") == "not_bytes"  # type: ignore[arg-type]


def test_sensor_datagram_to_decode_robot_is_wrong_type() -> None:
    assert reason(decode_robot, encode_sensor(full_command())) == "wrong_type"
    assert reason(decode_sensor, encode_robot(full_feedback())) == "wrong_type"


def test_missing_required_field() -> None:
    m = robot_msg()
    m.feedBack.cartesian.pos.ClearField("y")
    assert reason(decode_robot, m.SerializePartialToString()) == "missing_field"


def test_unknown_enum_value_is_missing_field() -> None:
    base = robot_msg()
    base.ClearField("motorState")
    data = base.SerializeToString()
    m = pb.EgmRobot()
    m.motorState.state = pb.EgmMotorState.MOTORS_ON
    tail = m.SerializeToString()  # b'"\x02\x08\x01'
    patched = data + tail[:-1] + b"\x09"  # motorState.state = 9: not a MotorStateType
    assert reason(decode_robot, patched) == "missing_field"


def test_robot_without_joints_or_seqno_is_missing_field() -> None:
    m = robot_msg()
    m.feedBack.ClearField("joints")
    assert reason(decode_robot, m.SerializeToString()) == "missing_field"
    m = robot_msg()
    m.header.ClearField("seqno")
    assert reason(decode_robot, m.SerializeToString()) == "missing_field"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite(bad: float) -> None:
    m = robot_msg()
    m.feedBack.joints.joints[2] = bad
    assert reason(decode_robot, m.SerializeToString()) == "non_finite"
    m = robot_msg()
    m.measuredForce.force[0] = bad
    assert reason(decode_robot, m.SerializeToString()) == "non_finite"
    m = robot_msg()
    m.utilizationRate = bad
    assert reason(decode_robot, m.SerializeToString()) == "non_finite"
    s = pb.EgmSensor()
    s.planned.cartesian.pos.x, s.planned.cartesian.pos.y, s.planned.cartesian.pos.z = 0, bad, 0
    assert reason(decode_sensor, s.SerializeToString()) == "non_finite"


def test_too_many_values() -> None:
    m = robot_msg()
    m.feedBack.joints.joints.append(0.0)
    assert reason(decode_robot, m.SerializeToString()) == "too_many_values"
    m = robot_msg()
    m.RAPIDfromRobot.dnum.append(1.0)  # 41
    assert reason(decode_robot, m.SerializeToString()) == "too_many_values"


def test_wrong_count() -> None:
    m = robot_msg()
    del m.feedBack.joints.joints[5]
    assert reason(decode_robot, m.SerializeToString()) == "wrong_count"
    s = pb.EgmSensor()
    s.speedRef.cartesians.value.extend([1.0, 2.0, 3.0])
    assert reason(decode_sensor, s.SerializeToString()) == "wrong_count"


@pytest.mark.parametrize("q", [(2.0, 0, 0, 0), (0.0, 0, 0, 0), (0.9, 0, 0, 0)])
def test_bad_quaternion(q: tuple[float, float, float, float]) -> None:
    m = robot_msg()
    o = m.feedBack.cartesian.orient
    o.u0, o.u1, o.u2, o.u3 = q
    assert reason(decode_robot, m.SerializeToString()) == "bad_quaternion"


def test_decode_error_wraps_cause() -> None:
    with pytest.raises(EgmDecodeError) as info:
        decode_robot(b"\x0a\x05\x08")
    assert info.value.__cause__ is not None
    assert isinstance(info.value, ValueError)


# --------------------------------------------------------------------------- encoder checks


def test_encoder_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        encode_sensor(SensorCommand(seqno=0, joints=np.zeros(5)))
    with pytest.raises(ValueError):
        encode_sensor(SensorCommand(seqno=0, joints=np.array([0, 0, 0, 0, 0, math.nan])))
    with pytest.raises(ValueError):
        encode_sensor(SensorCommand(seqno=0, quaternion=np.array([2.0, 0, 0, 0])))
    with pytest.raises(ValueError):
        encode_sensor(SensorCommand(seqno=2**32))
    with pytest.raises(ValueError):
        encode_robot(RobotFeedback(seqno=0, time_ms=None, joints=np.full(6, 1e308)))
