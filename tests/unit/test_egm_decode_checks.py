"""The EGM decoders' checks, field by field: what each bad datagram is called, that the
detail names the field, which fields are optional, and the pose rules of the EGM manual.

Expected values come from the protobuf wire format (a key is field << 3 | wire type; wire types
0 varint, 1 fixed64, 2 length-delimited, 5 fixed32; 3, 4, 6, 7 are not valid; a varint is at
most 10 bytes) and from /work/shared/EGM.md (mm, degrees, u0 = w, Euler ZYX in degrees, all
EgmRobot fields optional, at most 6 values per repeated field and 40 RAPID numbers).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

import numpy as np
import pytest

from forceplan.adapters.egm import (
    MAX_DATAGRAM,
    EgmDecodeError,
    decode_robot,
    decode_sensor,
)
from forceplan.adapters.egm import egm_pb2 as pb
from forceplan.adapters.egm.codec import decode_robot_state
from tests.assertions import assert_close

Decoder = Callable[[bytes], object]
DECODERS = [decode_robot, decode_sensor]
UNKNOWN = 15  # a field number neither message defines: parsers skip it


def _error(fn: Decoder, data: bytes) -> EgmDecodeError:
    with pytest.raises(EgmDecodeError) as info:
        fn(data)
    return info.value


def _key(field: int, wire: int) -> bytes:
    return bytes([field << 3 | wire])


def _robot() -> pb.EgmRobot:
    """The least a robot must send: header.seqno and six measured joints (degrees)."""
    m = pb.EgmRobot()
    m.header.seqno = 5
    m.feedBack.joints.joints.extend([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    return m


def _sensor() -> pb.EgmSensor:
    m = pb.EgmSensor()
    m.header.seqno = 7
    return m


def _rotation(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q.tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _zyx(x_deg: float, y_deg: float, z_deg: float) -> np.ndarray:
    """R = Rz(z) Ry(y) Rx(x), the manual's EgmEuler convention."""
    x, y, z = (math.radians(a) for a in (x_deg, y_deg, z_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    rotation: np.ndarray = rz @ ry @ rx
    return rotation


# --------------------------------------------------------------------------- not a message


def test_the_error_text_is_the_reason_then_the_detail() -> None:
    assert str(EgmDecodeError("truncated", "empty datagram")) == "truncated: empty datagram"
    bare = EgmDecodeError("oversized")
    assert str(bare) == "oversized"
    assert (bare.reason, bare.detail) == ("oversized", "")


@pytest.mark.parametrize(
    ("data", "why"),
    [
        (_key(UNKNOWN, 0), "truncated"),  # a key and no value
        (_key(UNKNOWN, 0) + b"\xff", "truncated"),  # the varint goes on past the end
        (_key(UNKNOWN, 1) + bytes(7), "truncated"),  # fixed64 with 7 of its 8 bytes
        (_key(UNKNOWN, 5) + bytes(3), "truncated"),  # fixed32 with 3 of its 4 bytes
        (_key(UNKNOWN, 2) + b"\x05ab", "truncated"),  # 5 bytes announced, 2 sent
        # the same cut field after a complete one of each wire type
        (_key(UNKNOWN, 0) + b"\x01" + _key(UNKNOWN, 2) + b"\x05ab", "truncated"),
        (_key(UNKNOWN, 1) + bytes(8) + _key(UNKNOWN, 2) + b"\x05ab", "truncated"),
        (_key(UNKNOWN, 5) + bytes(4) + _key(UNKNOWN, 2) + b"\x05ab", "truncated"),
        (_key(UNKNOWN, 2) + b"\x02\x00\x00" + _key(UNKNOWN, 2) + b"\x05ab", "truncated"),
        (_key(UNKNOWN, 3), "not_protobuf"),  # start group: not in proto2 EGM
        (_key(UNKNOWN, 4), "not_protobuf"),  # end group
        (_key(UNKNOWN, 6), "not_protobuf"),  # no such wire type
        (_key(UNKNOWN, 7), "not_protobuf"),
        (b"\x01\x00", "not_protobuf"),  # field number 0 (wire 1)
        (b"\x02\x00", "not_protobuf"),  # field number 0 (wire 2)
        # an 11-byte varint, even with a cut field after it
        (_key(UNKNOWN, 0) + b"\xff" * 10 + b"\x01" + _key(UNKNOWN, 2) + b"\x05ab", "not_protobuf"),
        # a two-byte length (128) skipped correctly, then a field number 0
        (_key(UNKNOWN, 2) + b"\x80\x01" + bytes(128) + b"\x00", "not_protobuf"),
        # complete on the outside, garbage inside the header: not cut, just not EGM
        (b"\x0a\x01\x00", "not_protobuf"),
    ],
)
def test_a_bad_encoding_is_called_truncated_or_not_protobuf(data: bytes, why: str) -> None:
    for fn, name in ((decode_robot, "EgmRobot"), (decode_sensor, "EgmSensor")):
        error = _error(fn, data)
        assert error.reason == why, name
        assert error.detail.startswith(f"{name} ({len(data)} bytes): "), error.detail


def test_bytearray_and_memoryview_decode_like_bytes() -> None:
    data = _robot().SerializeToString()
    joints = np.radians([10, 20, 30, 40, 50, 60])
    for fn in (decode_robot, decode_robot_state):
        for view in (bytearray(data), memoryview(data)):
            out = fn(view)
            assert out.seqno == 5
            assert_close(out.joints, joints)
    command = _sensor()
    command.planned.joints.joints.extend([90.0] * 6)
    decoded = decode_sensor(memoryview(command.SerializeToString()))
    assert decoded.seqno == 7
    assert_close(decoded.joints, [math.pi / 2] * 6)


def test_not_bytes_names_what_was_given() -> None:
    error = _error(decode_robot, "text")  # type: ignore[arg-type]
    assert (error.reason, error.detail) == ("not_bytes", "expected bytes, got str")


def test_empty_datagram_detail() -> None:
    assert _error(decode_sensor, b"").detail == "empty datagram"


def test_a_datagram_of_exactly_the_limit_is_read_and_one_byte_more_is_not() -> None:
    """A robot datagram padded with an unknown field to 4096 bytes, then to 4097."""
    base = _robot().SerializeToString()
    pad = MAX_DATAGRAM - len(base) - 3  # key (1 byte) + a 2-byte length
    data = base + _key(UNKNOWN, 2) + bytes([pad & 0x7F | 0x80, pad >> 7]) + bytes(pad)
    assert len(data) == MAX_DATAGRAM
    assert decode_robot(data).seqno == 5
    error = _error(decode_robot, data + b"\x00")
    assert (error.reason, error.detail) == ("oversized", f"{MAX_DATAGRAM + 1} bytes > 4096")


# --------------------------------------------------------------------------- the other side


def _packed_speed_sensor(mtype: int) -> bytes:
    """An EgmSensor whose speedRef.cartesians are packed doubles (valid proto2): as an EgmRobot
    the same bytes are planned.cartesian holding 48 bytes that are no EgmPose."""
    values = struct.pack("<6d", 1, 2, 3, 4, 5, 6)
    cartesians = b"\x0a" + bytes([len(values)]) + values
    speed_ref = b"\x12" + bytes([len(cartesians)]) + cartesians
    header = b"\x0a\x04\x08\x01\x18" + bytes([mtype])
    return header + b"\x1a" + bytes([len(speed_ref)]) + speed_ref


def test_a_sensor_datagram_the_robot_parser_cannot_read_is_still_wrong_type() -> None:
    data = _packed_speed_sensor(pb.EgmHeader.MSGTYPE_CORRECTION)
    assert decode_sensor(data).cartesian_speeds is not None  # a good command ...
    error = _error(decode_robot, data)  # ... on the robot's port
    assert (error.reason, error.detail) == ("wrong_type", "EgmSensor sent to EgmRobot")


def test_without_a_correction_mtype_it_does_not_claim_to_be_a_sensor() -> None:
    """mtype UNDEFINED contradicts nothing: the bytes are just no EgmRobot."""
    data = _packed_speed_sensor(pb.EgmHeader.MSGTYPE_UNDEFINED)
    assert _error(decode_robot, data).reason == "not_protobuf"


def test_a_robot_datagram_the_sensor_parser_cannot_read_is_still_wrong_type() -> None:
    """planned.cartesian.pos (27 bytes) read as a sensor is speedRef.cartesians as packed
    doubles, which must be a multiple of 8 bytes: unreadable, but its mtype is DATA."""
    m = _robot()
    m.header.mtype = pb.EgmHeader.MSGTYPE_DATA
    pos = m.planned.cartesian.pos
    pos.x, pos.y, pos.z = 1.0, 2.0, 3.0
    error = _error(decode_sensor, m.SerializeToString())
    assert (error.reason, error.detail) == ("wrong_type", "EgmRobot sent to EgmSensor")
    m.header.mtype = pb.EgmHeader.MSGTYPE_UNDEFINED
    assert _error(decode_sensor, m.SerializeToString()).reason == "not_protobuf"


def test_a_contradicting_mtype_is_named() -> None:
    robot = _robot()
    robot.header.mtype = pb.EgmHeader.MSGTYPE_CORRECTION
    error = _error(decode_robot, robot.SerializeToString())
    assert (error.reason, error.detail) == ("wrong_type", "EgmRobot with mtype MSGTYPE_CORRECTION")
    sensor = _sensor()
    sensor.header.mtype = pb.EgmHeader.MSGTYPE_DATA
    error = _error(decode_sensor, sensor.SerializeToString())
    assert (error.reason, error.detail) == ("wrong_type", "EgmSensor with mtype MSGTYPE_DATA")


# --------------------------------------------------------------------------- field by field


def _robot_with(change: Callable[[pb.EgmRobot], object]) -> bytes:
    m = _robot()
    change(m)
    return m.SerializePartialToString()


def _sensor_with(change: Callable[[pb.EgmSensor], object]) -> bytes:
    m = _sensor()
    change(m)
    return m.SerializePartialToString()


def _set_pos(c: pb.EgmCartesian, y: float = 2.0) -> None:
    c.x, c.y, c.z = 1.0, y, 3.0


def _set_orient(o: pb.EgmQuaternion, w: float) -> None:
    o.u0, o.u1, o.u2, o.u3 = w, 0.0, 0.0, 0.0


def _set_euler(e: pb.EgmEuler, z: float) -> None:
    e.x, e.y, e.z = 0.0, 0.0, z


ROBOT_CASES: list[tuple[str, Callable[[pb.EgmRobot], object], str, str]] = [
    ("no seqno", lambda m: m.header.ClearField("seqno"), "missing_field", "header.seqno"),
    ("no joints", lambda m: m.feedBack.ClearField("joints"), "missing_field", "feedBack.joints"),
    ("5 joints", lambda m: m.feedBack.joints.joints.pop(), "wrong_count", "feedBack.joints"),
    (
        "7 joints",
        lambda m: m.feedBack.joints.joints.append(0.0),
        "too_many_values",
        "feedBack.joints",
    ),
    (
        "nan joint",
        lambda m: m.feedBack.joints.joints.__setitem__(1, math.nan),
        "non_finite",
        "feedBack.joints",
    ),
    (
        "empty pos",
        lambda m: m.feedBack.cartesian.pos.SetInParent(),
        "missing_field",
        "feedBack.cartesian.pos.x",
    ),
    (
        "nan pos",
        lambda m: _set_pos(m.feedBack.cartesian.pos, math.nan),
        "non_finite",
        "feedBack.cartesian.pos",
    ),
    (
        "long orient",
        lambda m: _set_orient(m.feedBack.cartesian.orient, 1.5),
        "bad_quaternion",
        "feedBack.cartesian.orient",
    ),
    (
        "nan orient",
        lambda m: _set_orient(m.feedBack.cartesian.orient, math.nan),
        "non_finite",
        "feedBack.cartesian.orient",
    ),
    (
        "nan euler",
        lambda m: _set_euler(m.feedBack.cartesian.euler, math.nan),
        "non_finite",
        "feedBack.cartesian.euler",
    ),
    (
        "5 planned",
        lambda m: m.planned.joints.joints.extend([0.0] * 5),
        "wrong_count",
        "planned.joints",
    ),
    (
        "nan planned pos",
        lambda m: _set_pos(m.planned.cartesian.pos, math.inf),
        "non_finite",
        "planned.cartesian.pos",
    ),
    (
        "short planned orient",
        lambda m: _set_orient(m.planned.cartesian.orient, 0.5),
        "bad_quaternion",
        "planned.cartesian.orient",
    ),
    (
        "5 forces",
        lambda m: m.measuredForce.force.extend([0.0] * 5),
        "wrong_count",
        "measuredForce.force",
    ),
    (
        "nan force",
        lambda m: m.measuredForce.force.extend([0.0] * 5 + [math.nan]),
        "non_finite",
        "measuredForce.force",
    ),
    (
        "nan utilisation",
        lambda m: setattr(m, "utilizationRate", math.nan),
        "non_finite",
        "utilizationRate",
    ),
    (
        "7 signals",
        lambda m: m.testSignals.signals.extend([0.0] * 7),
        "too_many_values",
        "testSignals.signals",
    ),
    (
        "7 quotas",
        lambda m: m.CollisionInfo.collDetQuota.extend([0.0] * 7),
        "too_many_values",
        "CollisionInfo.collDetQuota",
    ),
    (
        "41 dnum",
        lambda m: m.RAPIDfromRobot.dnum.extend([0.0] * 41),
        "too_many_values",
        "RAPIDfromRobot.dnum",
    ),
]

SENSOR_CASES: list[tuple[str, Callable[[pb.EgmSensor], object], str, str]] = [
    (
        "5 joints",
        lambda m: m.planned.joints.joints.extend([0.0] * 5),
        "wrong_count",
        "planned.joints",
    ),
    (
        "7 joints",
        lambda m: m.planned.joints.joints.extend([0.0] * 7),
        "too_many_values",
        "planned.joints",
    ),
    (
        "5 joint speeds",
        lambda m: m.speedRef.joints.joints.extend([0.0] * 5),
        "wrong_count",
        "speedRef.joints",
    ),
    (
        "3 speeds",
        lambda m: m.speedRef.cartesians.value.extend([0.0] * 3),
        "wrong_count",
        "speedRef.cartesians",
    ),
    (
        "41 dnum",
        lambda m: m.RAPIDtoRobot.dnum.extend([0.0] * 41),
        "too_many_values",
        "RAPIDtoRobot.dnum",
    ),
    (
        "nan pos",
        lambda m: _set_pos(m.planned.cartesian.pos, math.nan),
        "non_finite",
        "planned.cartesian.pos",
    ),
    (
        "nan euler",
        lambda m: _set_euler(m.planned.cartesian.euler, math.inf),
        "non_finite",
        "planned.cartesian.euler",
    ),
    (
        "long orient",
        lambda m: _set_orient(m.planned.cartesian.orient, 1.5),
        "bad_quaternion",
        "planned.cartesian.orient",
    ),
]


@pytest.mark.parametrize(
    ("case", "change", "why", "field"), ROBOT_CASES, ids=[c[0] for c in ROBOT_CASES]
)
def test_each_bad_robot_field_is_refused_with_its_name(
    case: str, change: Callable[[pb.EgmRobot], object], why: str, field: str
) -> None:
    data = _robot_with(change)
    for fn in (decode_robot, decode_robot_state):  # the same checks, in the same order
        error = _error(fn, data)
        assert error.reason == why, (case, fn.__name__)
        assert field in error.detail, (case, error.detail)  # fmt: skip


@pytest.mark.parametrize(
    ("case", "change", "why", "field"), SENSOR_CASES, ids=[c[0] for c in SENSOR_CASES]
)
def test_each_bad_sensor_field_is_refused_with_its_name(
    case: str, change: Callable[[pb.EgmSensor], object], why: str, field: str
) -> None:
    error = _error(decode_sensor, _sensor_with(change))
    assert error.reason == why, case
    assert field in error.detail, (case, error.detail)


def test_count_details_give_the_count_and_the_limit() -> None:
    assert _error(decode_robot, _robot_with(ROBOT_CASES[2][1])).detail == (
        "feedBack.joints: 5 values, need 6"
    )
    assert _error(decode_robot, _robot_with(ROBOT_CASES[3][1])).detail == (
        "feedBack.joints: 7 values > 6"
    )
    assert _error(decode_robot, _robot_with(ROBOT_CASES[-1][1])).detail == (
        "RAPIDfromRobot.dnum: 41 values > 40"
    )


def test_a_missing_required_field_is_named_with_its_path() -> None:
    m = _robot()
    m.feedBack.cartesian.pos.x = m.feedBack.cartesian.pos.z = 0.0  # y missing
    error = _error(decode_robot, m.SerializePartialToString())
    assert (error.reason, error.detail) == ("missing_field", "EgmRobot: feedBack.cartesian.pos.y")
    m.feedBack.cartesian.pos.Clear()  # all three missing: all three named
    assert _error(decode_robot, m.SerializePartialToString()).detail == (
        "EgmRobot: feedBack.cartesian.pos.x, feedBack.cartesian.pos.y, feedBack.cartesian.pos.z"
    )


def test_forty_rapid_numbers_are_accepted_from_the_sensor_too() -> None:
    data = _sensor_with(lambda m: m.RAPIDtoRobot.dnum.extend([0.5] * 40))
    dnum = decode_sensor(data).rapid_dnum
    assert dnum is not None and dnum.shape == (40,)


# --------------------------------------------------------------------------- optional fields


def test_every_optional_robot_field_left_out_decodes_as_none() -> None:
    out = decode_robot(_robot().SerializeToString())
    assert out.seqno == 5
    assert_close(out.joints, np.radians([10, 20, 30, 40, 50, 60]))
    for name in (
        "time_ms", "tcp_position", "tcp_quaternion", "planned_joints", "planned_position",
        "planned_quaternion", "clock_s", "mci_convergence_met", "measured_force", "fc_active",
        "utilization_rate", "move_index", "collision_triggered", "test_signals",
        "collision_quota", "rapid_dnum", "rapid_digital",
    ):  # fmt: skip
        assert getattr(out, name) is None, name


def test_a_submessage_sent_with_only_one_of_its_fields_gives_only_that_one() -> None:
    m = _robot()
    m.measuredForce.fcActive = True
    m.CollisionInfo.collsionTriggered = True
    m.RAPIDfromRobot.dnum.extend([2.5])
    out = decode_robot(m.SerializeToString())
    assert (out.fc_active, out.measured_force) == (True, None)
    assert (out.collision_triggered, out.collision_quota) == (True, None)
    assert out.rapid_digital is None
    assert_close(out.rapid_dnum, [2.5])


def test_an_optional_sensor_field_left_out_decodes_as_none() -> None:
    out = decode_sensor(_sensor_with(lambda m: m.RAPIDtoRobot.dnum.extend([1.0])))
    assert out.rapid_digital is None
    assert (out.joints, out.position, out.quaternion, out.cartesian_speeds) == (None,) * 4


def test_decoded_sensor_arrays_are_read_only() -> None:
    def change(m: pb.EgmSensor) -> None:
        m.planned.joints.joints.extend([0.0] * 6)
        m.speedRef.cartesians.value.extend([1.0] * 6)

    out = decode_sensor(_sensor_with(change))
    for array in (out.joints, out.cartesian_speeds):
        assert array is not None
        with pytest.raises(ValueError):
            array[0] = 2.0


# --------------------------------------------------------------------------- poses


@pytest.mark.parametrize("angles", [(30.0, -50.0, 110.0), (-120.0, 20.0, -35.0), (5.0, 80.0, 0.0)])
def test_euler_angles_are_zyx_in_degrees(angles: tuple[float, float, float]) -> None:
    """Angles where no axis is zero, so that every term of the conversion counts."""

    def change(m: pb.EgmSensor) -> None:
        _set_pos(m.planned.cartesian.pos)
        e = m.planned.cartesian.euler
        e.x, e.y, e.z = angles

    q = decode_sensor(_sensor_with(change)).quaternion
    assert q is not None
    assert float(np.linalg.norm(q)) == pytest.approx(1.0, abs=1e-12)
    assert_close(_rotation(q), _zyx(*angles), atol=1e-12)


def test_the_robot_pose_takes_the_quaternion_over_euler_and_euler_when_alone() -> None:
    """The robot's own feedback: orient when sent (euler is only a fallback), unlike a sensor
    command where euler wins."""
    m = _robot()
    _set_pos(m.feedBack.cartesian.pos)
    _set_orient(m.feedBack.cartesian.orient, 1.0)
    _set_euler(m.feedBack.cartesian.euler, 90.0)
    _set_pos(m.planned.cartesian.pos)
    _set_euler(m.planned.cartesian.euler, 90.0)  # no orient here
    out = decode_robot(m.SerializeToString())
    assert_close(out.tcp_quaternion, [1.0, 0.0, 0.0, 0.0])
    s = math.sqrt(0.5)
    assert_close(out.planned_quaternion, [s, 0.0, 0.0, s], atol=1e-12)
    assert_close(out.planned_position, [0.001, 0.002, 0.003])
    _set_orient(m.planned.cartesian.orient, 1.0)  # now both: the planned pose is orient too
    assert_close(decode_robot(m.SerializeToString()).planned_quaternion, [1.0, 0.0, 0.0, 0.0])


def test_a_near_unit_quaternion_is_normalised_on_every_component() -> None:
    """(0.5, −0.5, 0.5, 0.5) sent 0.8 % long, within the 1 % tolerance: each component comes
    back divided by the norm, for the robot's pose and for a command."""
    sent = 1.008 * np.array([0.5, -0.5, 0.5, 0.5])
    m = _robot()
    _set_pos(m.feedBack.cartesian.pos)
    o = m.feedBack.cartesian.orient
    o.u0, o.u1, o.u2, o.u3 = sent
    assert_close(decode_robot(m.SerializeToString()).tcp_quaternion, [0.5, -0.5, 0.5, 0.5])

    def change(s: pb.EgmSensor) -> None:
        _set_pos(s.planned.cartesian.pos)
        q = s.planned.cartesian.orient
        q.u0, q.u1, q.u2, q.u3 = sent

    assert_close(decode_sensor(_sensor_with(change)).quaternion, [0.5, -0.5, 0.5, 0.5])
