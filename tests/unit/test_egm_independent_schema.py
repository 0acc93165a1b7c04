"""Cross-check the EGM schema with an independently written one.

Two independent checks of the field table in shared/EGM.md:

1. a minimal hand-written protobuf wire codec (varint / fixed64 / length-delimited), which
   knows field numbers only from the table typed in below, decodes the project's datagrams
   and produces datagrams that the project decodes (both directions, units checked);
2. the compiled descriptor of ``forceplan.adapters.egm.egm_pb2`` is compared against the same table
   (number, label, type, name for every field, enum values).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest
from google.protobuf.descriptor import FieldDescriptor

from forceplan.adapters.egm import (
    MciState,
    MotorState,
    RapidState,
    RobotFeedback,
    SensorCommand,
    decode_robot,
    decode_sensor,
    egm_pb2,
    encode_robot,
    encode_sensor,
)
from tests.assertions import assert_close

# --------------------------------------------------------------------------- the table
# (number, label, type, name); type is a scalar name or a message name. Typed in from EGM.md.
OPT, R, REP = "optional", "required", "repeated"
TABLE: dict[str, list[tuple[int, str, str, str]]] = {
    "EgmHeader": [(1, OPT, "uint32", "seqno"), (2, OPT, "uint32", "tm"), (3, OPT, "enum", "mtype")],
    "EgmCartesian": [(1, R, "double", "x"), (2, R, "double", "y"), (3, R, "double", "z")],
    "EgmQuaternion": [(i + 1, R, "double", f"u{i}") for i in range(4)],
    "EgmEuler": [(1, R, "double", "x"), (2, R, "double", "y"), (3, R, "double", "z")],
    "EgmClock": [(1, R, "uint64", "sec"), (2, R, "uint64", "usec")],
    "EgmPose": [
        (1, OPT, "EgmCartesian", "pos"),
        (2, OPT, "EgmQuaternion", "orient"),
        (3, OPT, "EgmEuler", "euler"),
    ],
    "EgmCartesianSpeed": [(1, REP, "double", "value")],
    "EgmJoints": [(1, REP, "double", "joints")],
    "EgmExternalJoints": [(1, REP, "double", "joints")],
    "EgmPlanned": [
        (1, OPT, "EgmJoints", "joints"),
        (2, OPT, "EgmPose", "cartesian"),
        (3, OPT, "EgmJoints", "externalJoints"),
        (4, OPT, "EgmClock", "time"),
    ],
    "EgmSpeedRef": [
        (1, OPT, "EgmJoints", "joints"),
        (2, OPT, "EgmCartesianSpeed", "cartesians"),
        (3, OPT, "EgmJoints", "externalJoints"),
    ],
    "EgmPathCorr": [(1, R, "EgmCartesian", "pos"), (2, R, "uint32", "age")],
    "EgmFeedBack": [
        (1, OPT, "EgmJoints", "joints"),
        (2, OPT, "EgmPose", "cartesian"),
        (3, OPT, "EgmJoints", "externalJoints"),
        (4, OPT, "EgmClock", "time"),
    ],
    "EgmMotorState": [(1, R, "enum", "state")],
    "EgmMCIState": [(1, R, "enum", "state")],
    "EgmRapidCtrlExecState": [(1, R, "enum", "state")],
    "EgmTestSignals": [(1, REP, "double", "signals")],
    "EgmMeasuredForce": [(1, OPT, "bool", "fcActive"), (2, REP, "double", "force")],
    "EgmCollisionInfo": [(1, OPT, "bool", "collsionTriggered"), (2, REP, "double", "collDetQuota")],
    "EgmRAPIDdata": [(1, OPT, "bool", "digVal"), (2, REP, "double", "dnum")],
    "EgmRobot": [
        (1, OPT, "EgmHeader", "header"),
        (2, OPT, "EgmFeedBack", "feedBack"),
        (3, OPT, "EgmPlanned", "planned"),
        (4, OPT, "EgmMotorState", "motorState"),
        (5, OPT, "EgmMCIState", "mciState"),
        (6, OPT, "bool", "mciConvergenceMet"),
        (7, OPT, "EgmTestSignals", "testSignals"),
        (8, OPT, "EgmRapidCtrlExecState", "rapidExecState"),
        (9, OPT, "EgmMeasuredForce", "measuredForce"),
        (10, OPT, "double", "utilizationRate"),
        (11, OPT, "uint32", "moveIndex"),
        (12, OPT, "EgmCollisionInfo", "CollisionInfo"),
        (13, OPT, "EgmRAPIDdata", "RAPIDfromRobot"),
    ],
    "EgmSensor": [
        (1, OPT, "EgmHeader", "header"),
        (2, OPT, "EgmPlanned", "planned"),
        (3, OPT, "EgmSpeedRef", "speedRef"),
        (4, OPT, "EgmRAPIDdata", "RAPIDtoRobot"),
    ],
    "EgmSensorPathCorr": [(1, OPT, "EgmHeader", "header"), (2, OPT, "EgmPathCorr", "pathCorr")],
}
ENUMS = {
    ("EgmHeader", "MessageType"): [
        "MSGTYPE_UNDEFINED",
        "MSGTYPE_COMMAND",
        "MSGTYPE_DATA",
        "MSGTYPE_CORRECTION",
        "MSGTYPE_PATH_CORRECTION",
    ],
    ("EgmMotorState", "MotorStateType"): ["MOTORS_UNDEFINED", "MOTORS_ON", "MOTORS_OFF"],
    ("EgmMCIState", "MCIStateType"): ["MCI_UNDEFINED", "MCI_ERROR", "MCI_STOPPED", "MCI_RUNNING"],
    ("EgmRapidCtrlExecState", "RapidCtrlExecStateType"): [
        "RAPID_UNDEFINED",
        "RAPID_STOPPED",
        "RAPID_RUNNING",
    ],
}
DATA, CORRECTION = 2, 3

# --------------------------------------------------------------------------- wire codec


def varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def tag(field: int, wire: int) -> bytes:
    return varint(field << 3 | wire)


def f_varint(field: int, n: int) -> bytes:
    return tag(field, 0) + varint(n)


def f_double(field: int, x: float) -> bytes:
    return tag(field, 1) + struct.pack("<d", x)


def f_msg(field: int, body: bytes) -> bytes:
    return tag(field, 2) + varint(len(body)) + body


def f_doubles(field: int, xs: list[float]) -> bytes:  # proto2 default: not packed
    return b"".join(f_double(field, x) for x in xs)


Fields = dict[int, list[Any]]


def read_varint(b: bytes, i: int) -> tuple[int, int]:
    n = shift = 0
    while True:
        c = b[i]
        i += 1
        n |= (c & 0x7F) << shift
        shift += 7
        if not c & 0x80:
            return n, i


def parse(b: bytes) -> Fields:
    """Flat parse: field -> list of int (varint), float (fixed64 as double), bytes (len)."""
    out: Fields = {}
    i = 0
    while i < len(b):
        key, i = read_varint(b, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            v: Any
            v, i = read_varint(b, i)
        elif wire == 1:
            (v,) = struct.unpack_from("<d", b, i)
            i += 8
        elif wire == 2:
            n, i = read_varint(b, i)
            v = b[i : i + n]
            i += n
        else:
            raise AssertionError(f"unexpected wire type {wire}")
        out.setdefault(field, []).append(v)
    assert i == len(b)
    return out


def sub(f: Fields, *path: int) -> Fields:
    for p in path:
        f = parse(f[p][-1])
    return f


def doubles(f: Fields, field: int) -> list[float]:
    vals: list[float] = []
    for v in f.get(field, []):
        if isinstance(v, bytes):  # accept packed too, as a proto2 parser must
            vals.extend(struct.unpack(f"<{len(v) // 8}d", v))
        else:
            vals.append(v)
    return vals


def one(f: Fields, field: int) -> Any:
    return f[field][-1]


def xyz(f: Fields) -> list[float]:
    return [one(f, 1), one(f, 2), one(f, 3)]


# --------------------------------------------------------------------------- robot -> sensor


def test_project_robot_datagram_decoded_by_hand() -> None:
    fb = RobotFeedback(
        seqno=77,
        time_ms=308,
        joints=np.array([math.pi / 2, -math.pi / 6, 0, 0, 0, math.pi]),
        tcp_position=np.array([0.5, -0.125, 1.0]),
        tcp_quaternion=np.array([0.0, 0.0, 1.0, 0.0]),
        planned_joints=np.zeros(6),
        clock_s=1000.5,
        motor_state=MotorState.ON,
        mci_state=MciState.STOPPED,
        rapid_state=RapidState.RUNNING,
        mci_convergence_met=True,
        measured_force=np.array([1, 2, 3, 4, 5, 6.0]),
        fc_active=True,
        utilization_rate=12.5,
        move_index=3,
        collision_triggered=True,
        test_signals=np.array([9.0]),
        rapid_dnum=np.array([1.0, 2.0]),
        rapid_digital=True,
    )
    top = parse(encode_robot(fb))
    h = sub(top, 1)
    assert (one(h, 1), one(h, 2), one(h, 3)) == (77, 308, DATA)
    joints = doubles(sub(top, 2, 1), 1)
    assert joints == pytest.approx([90, -30, 0, 0, 0, 180])
    assert xyz(sub(top, 2, 2, 1)) == pytest.approx([500, -125, 1000])
    q = sub(top, 2, 2, 2)
    assert [one(q, k) for k in (1, 2, 3, 4)] == [0.0, 0.0, 1.0, 0.0]
    t = sub(top, 2, 4)
    assert (one(t, 1), one(t, 2)) == (1000, 500000)
    assert doubles(sub(top, 3, 1), 1) == [0.0] * 6
    assert one(sub(top, 4), 1) == 1  # MOTORS_ON
    assert one(sub(top, 5), 1) == 2  # MCI_STOPPED
    assert one(top, 6) == 1  # mciConvergenceMet
    assert doubles(sub(top, 7), 1) == [9.0]
    assert one(sub(top, 8), 1) == 2  # RAPID_RUNNING
    mf = sub(top, 9)
    assert one(mf, 1) == 1 and doubles(mf, 2) == [1, 2, 3, 4, 5, 6]
    assert one(top, 10) == 12.5
    assert one(top, 11) == 3
    assert one(sub(top, 12), 1) == 1
    rd = sub(top, 13)
    assert one(rd, 1) == 1 and doubles(rd, 2) == [1.0, 2.0]


def test_hand_robot_datagram_decoded_by_project() -> None:
    header = f_varint(1, 5) + f_varint(2, 20) + f_varint(3, DATA)
    pose = f_msg(1, f_double(1, 500) + f_double(2, 0) + f_double(3, 250)) + f_msg(
        2, f_double(1, 1) + f_double(2, 0) + f_double(3, 0) + f_double(4, 0)
    )
    feedback = f_msg(1, f_doubles(1, [90, 0, -90, 0, 45, 0])) + f_msg(2, pose)
    force = f_varint(1, 1) + f_doubles(2, [0, 0, -10, 0, 0, 0.5])
    data = (
        f_msg(1, header)
        + f_msg(2, feedback)
        + f_msg(4, f_varint(1, 2))  # MOTORS_OFF
        + f_msg(5, f_varint(1, 3))  # MCI_RUNNING
        + f_msg(8, f_varint(1, 1))  # RAPID_STOPPED
        + f_msg(9, force)
        + f_double(10, 55.0)
        + f_varint(11, 42)
        + f_msg(12, f_varint(1, 0) + f_doubles(2, [0.25]))
    )
    fb = decode_robot(data)
    assert (fb.seqno, fb.time_ms) == (5, 20)
    assert_close(fb.joints, np.deg2rad([90, 0, -90, 0, 45, 0]))
    assert_close(fb.tcp_position, [0.5, 0, 0.25])
    assert_close(fb.tcp_quaternion, [1, 0, 0, 0])
    assert fb.motor_state is MotorState.OFF
    assert fb.mci_state is MciState.RUNNING
    assert fb.rapid_state is RapidState.STOPPED
    assert fb.fc_active is True
    assert_close(fb.measured_force, [0, 0, -10, 0, 0, 0.5])
    assert fb.utilization_rate == 55.0 and fb.move_index == 42
    assert fb.collision_triggered is False
    assert_close(fb.collision_quota, [0.25])


def test_packed_doubles_are_accepted() -> None:
    """A proto2 parser must accept packed encoding of repeated scalars too."""
    packed = struct.pack("<6d", 10, 20, 30, 40, 50, 60)
    data = f_msg(1, f_varint(1, 0)) + f_msg(2, f_msg(1, f_msg(1, packed)))
    assert_close(decode_robot(data).joints, np.deg2rad([10, 20, 30, 40, 50, 60]))


# --------------------------------------------------------------------------- sensor -> robot


def test_project_sensor_datagram_decoded_by_hand() -> None:
    cmd = SensorCommand(
        seqno=3,
        time_ms=12,
        joints=np.array([0, math.pi / 4, 0, 0, 0, 0]),
        position=np.array([0.25, 0.5, -0.75]),
        quaternion=np.array([math.sqrt(0.5), math.sqrt(0.5), 0, 0]),
        joint_speeds=np.array([math.pi / 18, 0, 0, 0, 0, 0]),
        cartesian_speeds=np.array([0.01, 0.02, 0.03, math.pi, 0, 0]),
        rapid_dnum=np.array([7.0]),
    )
    top = parse(encode_sensor(cmd))
    h = sub(top, 1)
    assert (one(h, 1), one(h, 2), one(h, 3)) == (3, 12, CORRECTION)
    assert doubles(sub(top, 2, 1), 1) == pytest.approx([0, 45, 0, 0, 0, 0])
    assert xyz(sub(top, 2, 2, 1)) == pytest.approx([250, 500, -750])
    q = sub(top, 2, 2, 2)
    assert [one(q, k) for k in (1, 2, 3, 4)] == pytest.approx([math.sqrt(0.5)] * 2 + [0, 0])
    assert doubles(sub(top, 3, 1), 1) == pytest.approx([10, 0, 0, 0, 0, 0])
    assert doubles(sub(top, 3, 2), 1) == pytest.approx([10, 20, 30, 180, 0, 0])
    assert doubles(sub(top, 4), 2) == [7.0]


def test_hand_sensor_datagram_decoded_by_project() -> None:
    """What abb-robot-client sends: mtype CORRECTION, seqno, joints in degrees, no tm."""
    data = f_msg(1, f_varint(1, 8) + f_varint(3, CORRECTION)) + f_msg(
        2, f_msg(1, f_doubles(1, [0, 90, 0, 0, -90, 0]))
    )
    cmd = decode_sensor(data)
    assert cmd.seqno == 8 and cmd.time_ms is None
    assert_close(cmd.joints, [0, math.pi / 2, 0, 0, -math.pi / 2, 0])
    pose = f_msg(1, f_double(1, 100) + f_double(2, 200) + f_double(3, 300)) + f_msg(
        2, f_double(1, 0) + f_double(2, 0) + f_double(3, 0) + f_double(4, 1)
    )
    speeds = f_msg(2, f_doubles(1, [1000, 0, 0, 0, 0, 90]))
    cmd = decode_sensor(f_msg(2, f_msg(2, pose)) + f_msg(3, speeds))
    assert_close(cmd.position, [0.1, 0.2, 0.3])
    assert_close(cmd.quaternion, [0, 0, 0, 1])
    assert_close(cmd.cartesian_speeds, [1, 0, 0, 0, 0, math.pi / 2])


# --------------------------------------------------------------------------- descriptor


_TYPES = {
    FieldDescriptor.TYPE_DOUBLE: "double",
    FieldDescriptor.TYPE_UINT32: "uint32",
    FieldDescriptor.TYPE_UINT64: "uint64",
    FieldDescriptor.TYPE_BOOL: "bool",
    FieldDescriptor.TYPE_ENUM: "enum",
}


def _label(f: FieldDescriptor) -> str:
    if f.is_repeated:
        return REP
    return R if f.is_required else OPT


@pytest.mark.parametrize("name", sorted(TABLE))
def test_descriptor_matches_table(name: str) -> None:
    d = egm_pb2.DESCRIPTOR.message_types_by_name[name]
    got = sorted(
        (
            f.number,
            _label(f),
            f.message_type.name if f.message_type is not None else _TYPES[f.type],
            f.name,
        )
        for f in d.fields
    )
    assert got == sorted(TABLE[name])
    for f in d.fields:
        if f.is_repeated:
            assert not f.is_packed, f"{name}.{f.name} must not be packed (proto2 default)"


def test_enums_match_table() -> None:
    for (msg, enum), names in ENUMS.items():
        e = egm_pb2.DESCRIPTOR.message_types_by_name[msg].enum_types_by_name[enum]
        assert [(v.name, v.number) for v in e.values] == [(n, i) for i, n in enumerate(names)]
    assert egm_pb2.DESCRIPTOR.package == "abb.egm"
    assert set(egm_pb2.DESCRIPTOR.message_types_by_name) == set(TABLE)
