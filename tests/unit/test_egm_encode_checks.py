"""The EGM encoders' checks and field presence, read back with the generated protobuf classes.

From /work/shared/EGM.md: seqno and tm are uint32, EgmClock is (sec, usec) since 1970, a
submessage is sent when any of its fields is, at most 6 values per repeated field and 40 RAPID
numbers, positions in mm, quaternions u0 = w; the encoders take SI values and name the
argument in a ValueError.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from forceplan.adapters.egm import RobotFeedback, SensorCommand, encode_robot, encode_sensor
from forceplan.adapters.egm import egm_pb2 as pb

ZEROS = np.zeros(6)


def _robot(**fields: Any) -> pb.EgmRobot:
    m = pb.EgmRobot()
    m.ParseFromString(encode_robot(RobotFeedback(seqno=1, time_ms=None, joints=ZEROS, **fields)))
    return m


def _sensor(**fields: Any) -> pb.EgmSensor:
    m = pb.EgmSensor()
    m.ParseFromString(encode_sensor(SensorCommand(seqno=1, **fields)))
    return m


# --------------------------------------------------------------------------- header


@pytest.mark.parametrize("field", ["seqno", "time_ms"])
def test_header_numbers_are_uint32(field: str) -> None:
    top = 2**32 - 1
    base: dict[str, Any] = {"seqno": 0, "time_ms": 0}
    robot = pb.EgmRobot()
    robot.ParseFromString(encode_robot(RobotFeedback(**{**base, field: top}, joints=ZEROS)))
    assert (robot.header.seqno, robot.header.tm) == ((top, 0) if field == "seqno" else (0, top))
    sensor = pb.EgmSensor()
    sensor.ParseFromString(encode_sensor(SensorCommand(**{**base, field: top})))
    assert (sensor.header.seqno, sensor.header.tm) == (robot.header.seqno, robot.header.tm)
    for bad in (2**32, -1):
        with pytest.raises(ValueError, match=f"{field} {bad} outside uint32"):
            encode_robot(RobotFeedback(**{**base, field: bad}, joints=ZEROS))
        with pytest.raises(ValueError, match=f"{field} {bad} outside uint32"):
            encode_sensor(SensorCommand(**{**base, field: bad}))


# --------------------------------------------------------------------------- robot


def test_the_robot_clock_starts_at_zero_and_takes_fractions() -> None:
    assert (_robot(clock_s=0.0).feedBack.time.sec, _robot(clock_s=0.0).feedBack.time.usec) == (0, 0)
    half = _robot(clock_s=0.5).feedBack.time
    assert (half.sec, half.usec) == (0, 500_000)
    for bad in (-0.001, math.inf, math.nan):
        with pytest.raises(ValueError, match="clock_s"):
            _robot(clock_s=bad)


def test_a_non_finite_utilisation_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="utilization_rate: nan"):
        _robot(utilization_rate=math.nan)


def test_a_submessage_is_sent_when_any_one_of_its_fields_is() -> None:
    only_flag = _robot(fc_active=False, rapid_digital=False, collision_triggered=False)
    parts: tuple[Any, ...] = ("measuredForce", "RAPIDfromRobot", "CollisionInfo")
    for part in parts:
        assert only_flag.HasField(part), part  # a False flag is still sent
    assert only_flag.measuredForce.HasField("fcActive") and not only_flag.measuredForce.force
    assert not only_flag.RAPIDfromRobot.dnum and not only_flag.CollisionInfo.collDetQuota
    only_values = _robot(
        measured_force=np.arange(6.0), rapid_dnum=np.array([1.5]), collision_quota=np.array([0.5])
    )
    assert list(only_values.measuredForce.force) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert not only_values.measuredForce.HasField("fcActive")
    assert list(only_values.RAPIDfromRobot.dnum) == [1.5]
    assert not only_values.RAPIDfromRobot.HasField("digVal")
    assert list(only_values.CollisionInfo.collDetQuota) == [0.5]
    assert not only_values.CollisionInfo.HasField("collsionTriggered")
    bare = _robot()
    for part in (*parts, "testSignals", "planned"):
        assert not bare.HasField(part), part


def test_a_general_quaternion_goes_out_w_first_and_normalised() -> None:
    """(0.6, 0, 0, 0.8) sent 0.5 % long (within the 1 % tolerance): u0..u3 = w, x, y, z,
    divided by the norm."""
    q = _robot(tcp_position=np.zeros(3), tcp_quaternion=1.005 * np.array([0.6, 0.0, 0.0, 0.8]))
    o = q.feedBack.cartesian.orient
    assert (o.u0, o.u1, o.u2, o.u3) == pytest.approx((0.6, 0.0, 0.0, 0.8), abs=1e-15)
    s = _sensor(quaternion=1.005 * np.array([0.5, -0.5, 0.5, 0.5]))
    o = s.planned.cartesian.orient
    assert (o.u0, o.u1, o.u2, o.u3) == pytest.approx((0.5, -0.5, 0.5, 0.5), abs=1e-15)


# --------------------------------------------------------------------------- sensor


def test_a_pose_command_sends_no_joints_and_no_rapid_data() -> None:
    m = _sensor(position=np.array([0.5, -0.25, 1.0]), quaternion=np.array([1.0, 0, 0, 0]))
    assert not m.planned.HasField("joints")
    assert not m.HasField("RAPIDtoRobot")
    assert not m.HasField("speedRef")
    p = m.planned.cartesian.pos
    assert (p.x, p.y, p.z) == (500.0, -250.0, 1000.0)


def test_rapid_data_goes_out_when_either_part_is_given() -> None:
    flag = _sensor(rapid_digital=True)
    assert flag.HasField("RAPIDtoRobot") and flag.RAPIDtoRobot.digVal is True
    numbers = _sensor(rapid_dnum=np.arange(40.0))
    assert list(numbers.RAPIDtoRobot.dnum) == list(np.arange(40.0))
    assert not numbers.RAPIDtoRobot.HasField("digVal")


def test_plain_python_numbers_encode_like_float_arrays() -> None:
    """ints and tuples are as good as float64 arrays: same bytes."""
    as_arrays = SensorCommand(
        seqno=1, joints=np.array([0.0, 1.0, 0.0, 0.0, -1.0, 0.0]), position=np.array([1.0, 2, 3])
    )
    as_python = SensorCommand(seqno=1, joints=[0, 1, 0, 0, -1, 0], position=(1, 2, 3))  # type: ignore[arg-type]  # deliberately not arrays
    assert encode_sensor(as_python) == encode_sensor(as_arrays)
    other_dtypes = SensorCommand(
        seqno=1,
        joints=np.array([0, 1, 0, 0, -1, 0]),  # int64
        position=np.array([1.0, 2.0, 3.0], dtype=np.float32),
    )
    assert encode_sensor(other_dtypes) == encode_sensor(as_arrays)


# --------------------------------------------------------------------------- bad values by name


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("joints", np.zeros(5), r"joints: expected shape \(6,\), got \(5,\)"),
        ("joints", [0.0] * 7, r"joints: expected shape \(6,\), got \(7,\)"),
        ("position", np.zeros(4), r"position: expected shape \(3,\)"),
        ("position", [0.0, 0.0], r"position: expected shape \(3,\), got \(2,\)"),
        ("quaternion", np.zeros(3), r"quaternion: expected shape \(4,\)"),
        ("quaternion", np.array([2.0, 0, 0, 0]), r"quaternion: not a unit quaternion \(norm 2\)"),
        ("joint_speeds", np.zeros(5), r"joint_speeds: expected shape \(6,\)"),
        ("cartesian_speeds", np.zeros(3), r"cartesian_speeds: expected shape \(6,\)"),
        ("rapid_dnum", np.zeros(41), r"rapid_dnum: expected shape \(<=40,\), got \(41,\)"),
        ("joints", np.array([0, 0, 0, 0, 0, math.inf]), r"joints: non-finite value"),
    ],
)
def test_a_bad_command_value_is_refused_by_name(field: str, value: object, message: str) -> None:
    fields: dict[str, Any] = {field: value}
    with pytest.raises(ValueError, match=message):
        encode_sensor(SensorCommand(seqno=1, **fields))


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("joints", np.zeros(5), r"^joints: expected shape \(6,\)"),
        ("tcp_position", np.zeros(2), r"^tcp_position: expected shape \(3,\)"),
        ("tcp_quaternion", np.zeros(4), r"^tcp_quaternion: not a unit quaternion"),
        ("planned_joints", np.zeros(7), r"^planned_joints: expected shape \(6,\)"),
        ("planned_position", np.zeros(4), r"^planned_position: expected shape \(3,\)"),
        ("planned_quaternion", [1.0, 0.0, 0.0], r"^planned_quaternion: expected shape \(4,\)"),
        ("measured_force", np.zeros(5), r"^measured_force: expected shape \(6,\)"),
        ("test_signals", np.zeros(7), r"^test_signals: expected shape \(<=6,\), got \(7,\)"),
        ("collision_quota", [0.0] * 7, r"^collision_quota: expected shape \(<=6,\), got \(7,\)"),
        ("rapid_dnum", np.zeros(41), r"^rapid_dnum: expected shape \(<=40,\)"),
    ],
)
def test_a_bad_feedback_value_is_refused_by_name(field: str, value: object, message: str) -> None:
    fields: dict[str, Any] = {"joints": ZEROS, field: value}
    with pytest.raises(ValueError, match=message):
        encode_robot(RobotFeedback(seqno=1, time_ms=None, **fields))


def test_six_test_signals_and_forty_rapid_numbers_are_the_most_that_go_out() -> None:
    m = _robot(test_signals=np.arange(6.0), rapid_dnum=np.arange(40.0))
    assert len(m.testSignals.signals) == 6 and len(m.RAPIDfromRobot.dnum) == 40
