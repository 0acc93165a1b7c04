"""EGM codec: protobuf datagrams <-> SI dataclasses.

This is the only place in forceplan where EGM units are converted:

========================  ==========================  ====================
quantity                  wire (EGM)                  inside (SI)
========================  ==========================  ====================
joint positions           degrees                     radians
joint speeds              deg/s                       rad/s
TCP position              mm                          m
TCP linear speed          mm/s                        m/s
TCP angular speed         deg/s                       rad/s
orientation               quaternion u0..u3, u0 = w   ``[w, x, y, z]``
forces / torques          N, N·m                      N, N·m
========================  ==========================  ====================

Decoding checks meaning, not only structure, and raises :class:`EgmDecodeError` with a short,
stable ``reason``:

``"truncated"``        empty datagram, or a field runs past its end
``"oversized"``        longer than :data:`MAX_DATAGRAM` bytes
``"not_protobuf"``     not a valid protobuf encoding
``"wrong_type"``       ``header.mtype`` contradicts the message: the robot sends
                       ``MSGTYPE_DATA``, the sensor ``MSGTYPE_CORRECTION``; an absent or
                       ``MSGTYPE_UNDEFINED`` mtype is accepted (lenient clients)
``"missing_field"``    a proto2 ``required`` field is missing inside a present submessage
                       (also an unknown enum value: proto2 enums are closed, so the value is
                       moved to the unknown fields and the required ``state`` is missing), or
                       a field forceplan needs is absent (robot: ``header.seqno``,
                       ``feedBack.joints``)
``"non_finite"``       NaN or ±inf in any double that is decoded
``"too_many_values"``  a repeated field has more than 6 values (RAPID ``dnum``: 40)
``"wrong_count"``      a vector that must have exactly 6 values (joints, speeds, forces) has
                       1..5; an *empty* optional vector is treated as absent (``None``)
``"bad_quaternion"``   quaternion norm off by more than :data:`QUATERNION_TOLERANCE` (or
                       zero); quaternions within tolerance are normalised
``"bad_enum"``         enum value outside the known set (defensive; normally ``missing_field``)

Choices worth knowing: unknown fields are ignored (forward compatible). For the robot's pose,
``orient`` is used and ``euler`` only if no quaternion is sent; for the sensor's pose, ``euler``
wins over ``orient`` as the EGM manual says (ZYX convention, ``R = Rz(z) Ry(y) Rx(x)``).
``externalJoints`` are not decoded.

Encoders take already-SI values and raise :class:`ValueError` for programming errors (wrong
shape, non-finite values, seqno out of uint32 range).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final, TypeVar

import numpy as np
from google.protobuf.message import DecodeError, EncodeError

from forceplan.adapters.egm import egm_pb2 as pb
from forceplan.adapters.egm.messages import (
    FloatArray,
    MciState,
    MotorState,
    RapidState,
    RobotFeedback,
    SensorCommand,
)

__all__ = [
    "MAX_DATAGRAM",
    "MAX_RAPID_VALUES",
    "MAX_VALUES",
    "QUATERNION_TOLERANCE",
    "EgmDecodeError",
    "EgmError",
    "decode_robot",
    "decode_sensor",
    "encode_robot",
    "encode_sensor",
]

MAX_DATAGRAM: Final = 4096
"""Largest datagram accepted by the decoders, in bytes (a full EgmRobot is well under 1 kB)."""
MAX_VALUES: Final = 6
"""Most values in a repeated field (joints, speeds, forces, test signals)."""
MAX_RAPID_VALUES: Final = 40
"""Most ``EgmRAPIDdata.dnum`` values."""
QUATERNION_TOLERANCE: Final = 1e-2
"""Accepted ``| |q| - 1 |``; quaternions within it are normalised, others rejected."""

_M = TypeVar("_M", pb.EgmRobot, pb.EgmSensor)
_E = TypeVar("_E", MotorState, MciState, RapidState)

_DATA: Final = pb.EgmHeader.MSGTYPE_DATA
_CORRECTION: Final = pb.EgmHeader.MSGTYPE_CORRECTION
_UNDEFINED: Final = pb.EgmHeader.MSGTYPE_UNDEFINED
_UINT32: Final = 2**32

_DEG: Final = math.pi / 180.0  # rad per degree
_RAD: Final = 180.0 / math.pi  # degree per rad
_MM: Final = 1e-3  # m per mm
_CART_SPEED_TO_SI: Final = np.array([_MM, _MM, _MM, _DEG, _DEG, _DEG])
_CART_SPEED_TO_EGM: Final = np.array([1e3, 1e3, 1e3, _RAD, _RAD, _RAD])


class EgmError(Exception):
    """Root of the EGM adapter's exceptions."""


class EgmDecodeError(EgmError, ValueError):
    """A datagram could not be decoded into a meaningful EGM message.

    Attributes:
        reason: short stable name (see the module docstring), for counters and tests.
        detail: human-readable explanation.
    """

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


# --------------------------------------------------------------------------- parse helpers


def _read_varint(data: bytes, i: int) -> tuple[int, int] | str:
    """(value, index after it) of the varint at ``i``; or why not: ``"truncated"`` if it runs
    past the end, ``"not_protobuf"`` if it is longer than 10 bytes."""
    value = 0
    for k in range(10):
        if i + k >= len(data):
            return "truncated"
        byte = data[i + k]
        value |= (byte & 0x7F) << (7 * k)
        if not byte & 0x80:
            return value, i + k + 1
    return "not_protobuf"


def _classify_parse_failure(data: bytes) -> str:
    """Tell a truncated datagram from garbage by walking the top-level wire format."""
    i, n = 0, len(data)
    while i < n:
        read = _read_varint(data, i)
        if isinstance(read, str):
            return read
        key, i = read
        wire, field = key & 7, key >> 3
        if field == 0 or wire in (3, 4, 6, 7):
            return "not_protobuf"
        if wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        else:  # varint (0) or length-delimited (2)
            read = _read_varint(data, i)
            if isinstance(read, str):
                return read
            value, i = read
            if wire == 2:
                i += value
        if i > n:
            return "truncated"
    return "not_protobuf"


def _as_other_message(cls: type[pb.EgmRobot | pb.EgmSensor], raw: bytes) -> str | None:
    """On a parse failure: is this the other direction's message (by its mtype)?"""
    other, mtype = (pb.EgmSensor(), _CORRECTION) if cls is pb.EgmRobot else (pb.EgmRobot(), _DATA)
    try:
        other.ParseFromString(raw)
    except Exception:
        return None
    if other.header.HasField("mtype") and other.header.mtype == mtype:
        return type(other).__name__
    return None


def _parse(cls: type[_M], data: bytes | bytearray | memoryview) -> _M:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise EgmDecodeError("not_bytes", f"expected bytes, got {type(data).__name__}")
    raw = bytes(data)
    if not raw:
        raise EgmDecodeError("truncated", "empty datagram")
    if len(raw) > MAX_DATAGRAM:
        raise EgmDecodeError("oversized", f"{len(raw)} bytes > {MAX_DATAGRAM}")
    msg = cls()
    try:
        msg.ParseFromString(raw)
    except DecodeError as exc:
        other = _as_other_message(cls, raw)
        if other is not None:
            raise EgmDecodeError("wrong_type", f"{other} sent to {cls.__name__}") from exc
        raise EgmDecodeError(
            _classify_parse_failure(raw), f"{cls.__name__} ({len(raw)} bytes): {exc}"
        ) from exc
    except Exception as exc:  # any other parser failure is still a bad datagram
        raise EgmDecodeError("not_protobuf", f"{cls.__name__}: {exc!r}") from exc
    if not msg.IsInitialized():
        # FindInitializationErrors exists on both upb and pure-Python messages, not in stubs.
        missing: list[str] = getattr(msg, "FindInitializationErrors", list)()
        raise EgmDecodeError("missing_field", f"{cls.__name__}: {', '.join(missing) or '?'}")
    return msg


def _ro(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def _values(
    rep: Sequence[float],
    name: str,
    *,
    exact: int | None = None,
    limit: int = MAX_VALUES,
    scale: float | FloatArray = 1.0,
) -> FloatArray | None:
    """Repeated doubles -> checked, scaled, read-only array; ``None`` if empty."""
    n = len(rep)
    if n == 0:
        return None
    if n > limit:
        raise EgmDecodeError("too_many_values", f"{name}: {n} values > {limit}")
    if exact is not None and n != exact:
        raise EgmDecodeError("wrong_count", f"{name}: {n} values, need {exact}")
    values = list(rep)
    if not all(map(math.isfinite, values)):
        raise EgmDecodeError("non_finite", f"{name}: {values}")
    return _ro(np.array(values, dtype=np.float64) * scale)


def _finite(x: float, name: str) -> float:
    if not math.isfinite(x):
        raise EgmDecodeError("non_finite", f"{name}: {x}")
    return x


def _position(c: pb.EgmCartesian, name: str) -> FloatArray:
    xyz = (c.x, c.y, c.z)
    if not all(map(math.isfinite, xyz)):
        raise EgmDecodeError("non_finite", f"{name}: {list(xyz)}")
    return _ro(np.array((xyz[0] * _MM, xyz[1] * _MM, xyz[2] * _MM)))


def _normalised(q: FloatArray | tuple[float, ...], name: str) -> FloatArray:
    values = tuple(float(v) for v in q)
    if not all(map(math.isfinite, values)):
        raise EgmDecodeError("non_finite", f"{name}: {list(values)}")
    norm = math.sqrt(sum(v * v for v in values))
    if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
        raise EgmDecodeError("bad_quaternion", f"{name}: norm {norm:.6g}")
    return _ro(np.array([v / norm for v in values]))


def _quaternion(q: pb.EgmQuaternion, name: str) -> FloatArray:
    return _normalised((q.u0, q.u1, q.u2, q.u3), name)


def _quaternion_from_euler(e: pb.EgmEuler, name: str) -> FloatArray:
    """ABB Euler ZYX angles in degrees (``R = Rz(z) Ry(y) Rx(x)``) -> ``[w, x, y, z]``."""
    x, y, z = (_finite(v, name) * _DEG * 0.5 for v in (e.x, e.y, e.z))
    cx, sx, cy, sy, cz, sz = (
        math.cos(x),
        math.sin(x),
        math.cos(y),
        math.sin(y),
        math.cos(z),
        math.sin(z),
    )
    q = np.array(
        (
            cx * cy * cz + sx * sy * sz,
            sx * cy * cz - cx * sy * sz,
            cx * sy * cz + sx * cy * sz,
            cx * cy * sz - sx * sy * cz,
        )
    )
    return _normalised(q, name)


def _pose(
    pose: pb.EgmPose, name: str, *, euler_wins: bool
) -> tuple[FloatArray | None, FloatArray | None]:
    pos = _position(pose.pos, f"{name}.pos") if pose.HasField("pos") else None
    quat: FloatArray | None = None
    has_q, has_e = pose.HasField("orient"), pose.HasField("euler")
    if has_e and (euler_wins or not has_q):
        quat = _quaternion_from_euler(pose.euler, f"{name}.euler")
    elif has_q:
        quat = _quaternion(pose.orient, f"{name}.orient")
    return pos, quat


def _enum(cls: type[_E], value: int, name: str) -> _E:
    try:
        return cls(value)
    except ValueError as exc:
        raise EgmDecodeError("bad_enum", f"{name}: {value}") from exc


# --------------------------------------------------------------------------- decoders


def decode_robot(data: bytes | bytearray | memoryview) -> RobotFeedback:
    """Decode an ``EgmRobot`` datagram (robot -> sensor) into SI units.

    Raises:
        EgmDecodeError: the datagram is malformed or meaningless (see the module docstring).
    """
    m = _parse(pb.EgmRobot, data)
    h = m.header
    if not m.HasField("header") or not h.HasField("seqno"):
        raise EgmDecodeError("missing_field", "EgmRobot: header.seqno")
    if h.HasField("mtype") and h.mtype not in (_DATA, _UNDEFINED):
        raise EgmDecodeError(
            "wrong_type", f"EgmRobot with mtype {pb.EgmHeader.MessageType.Name(h.mtype)}"
        )
    fb = m.feedBack
    joints = _values(fb.joints.joints, "feedBack.joints", exact=6, scale=_DEG)
    if joints is None:
        raise EgmDecodeError("missing_field", "EgmRobot: feedBack.joints")
    tcp_pos, tcp_q = (
        _pose(fb.cartesian, "feedBack.cartesian", euler_wins=False)
        if fb.HasField("cartesian")
        else (None, None)
    )
    clock_s = fb.time.sec + fb.time.usec * 1e-6 if fb.HasField("time") else None
    pl = m.planned
    planned_joints = _values(pl.joints.joints, "planned.joints", exact=6, scale=_DEG)
    pl_pos, pl_q = (
        _pose(pl.cartesian, "planned.cartesian", euler_wins=False)
        if pl.HasField("cartesian")
        else (None, None)
    )
    mf = m.measuredForce
    ci = m.CollisionInfo
    rd = m.RAPIDfromRobot
    return RobotFeedback(
        seqno=h.seqno,
        time_ms=h.tm if h.HasField("tm") else None,
        joints=joints,
        tcp_position=tcp_pos,
        tcp_quaternion=tcp_q,
        planned_joints=planned_joints,
        planned_position=pl_pos,
        planned_quaternion=pl_q,
        clock_s=clock_s,
        motor_state=_enum(MotorState, m.motorState.state, "motorState"),
        mci_state=_enum(MciState, m.mciState.state, "mciState"),
        rapid_state=_enum(RapidState, m.rapidExecState.state, "rapidExecState"),
        mci_convergence_met=m.mciConvergenceMet if m.HasField("mciConvergenceMet") else None,
        measured_force=_values(mf.force, "measuredForce.force", exact=6),
        fc_active=mf.fcActive if mf.HasField("fcActive") else None,
        utilization_rate=(
            _finite(m.utilizationRate, "utilizationRate") if m.HasField("utilizationRate") else None
        ),
        move_index=m.moveIndex if m.HasField("moveIndex") else None,
        collision_triggered=ci.collsionTriggered if ci.HasField("collsionTriggered") else None,
        test_signals=_values(m.testSignals.signals, "testSignals.signals"),
        collision_quota=_values(ci.collDetQuota, "CollisionInfo.collDetQuota"),
        rapid_dnum=_values(rd.dnum, "RAPIDfromRobot.dnum", limit=MAX_RAPID_VALUES),
        rapid_digital=rd.digVal if rd.HasField("digVal") else None,
    )


def decode_sensor(data: bytes | bytearray | memoryview) -> SensorCommand:
    """Decode an ``EgmSensor`` datagram (sensor -> robot) into SI units.

    Lenient like a controller: header, seqno, tm and mtype may be absent.

    Raises:
        EgmDecodeError: the datagram is malformed or meaningless (see the module docstring).
    """
    m = _parse(pb.EgmSensor, data)
    h = m.header
    if h.HasField("mtype") and h.mtype not in (_CORRECTION, _UNDEFINED):
        raise EgmDecodeError(
            "wrong_type", f"EgmSensor with mtype {pb.EgmHeader.MessageType.Name(h.mtype)}"
        )
    pl = m.planned
    pos, quat = (
        _pose(pl.cartesian, "planned.cartesian", euler_wins=True)
        if pl.HasField("cartesian")
        else (None, None)
    )
    sr = m.speedRef
    rd = m.RAPIDtoRobot
    return SensorCommand(
        seqno=h.seqno,
        time_ms=h.tm if h.HasField("tm") else None,
        joints=_values(pl.joints.joints, "planned.joints", exact=6, scale=_DEG),
        position=pos,
        quaternion=quat,
        joint_speeds=_values(sr.joints.joints, "speedRef.joints", exact=6, scale=_DEG),
        cartesian_speeds=_values(
            sr.cartesians.value, "speedRef.cartesians", exact=6, scale=_CART_SPEED_TO_SI
        ),
        rapid_dnum=_values(rd.dnum, "RAPIDtoRobot.dnum", limit=MAX_RAPID_VALUES),
        rapid_digital=rd.digVal if rd.HasField("digVal") else None,
    )


# --------------------------------------------------------------------------- encoders


def _vec(
    value: object, name: str, n: int | None, scale: float | FloatArray = 1.0, limit: int = 6
) -> list[float]:
    a = value if isinstance(value, np.ndarray) else np.asarray(value, dtype=np.float64)
    if a.ndim != 1 or (n is not None and a.shape[0] != n) or a.shape[0] > limit:
        raise ValueError(
            f"{name}: expected shape ({n if n is not None else f'<={limit}'},), got {a.shape}"
        )
    # Plain floats: for six values this is several times cheaper than numpy with errstate,
    # and an overflow becomes inf (caught below) without a warning.
    values: list[float] = a.tolist() if a.dtype == np.float64 else [float(v) for v in a.tolist()]
    if isinstance(scale, np.ndarray):
        out = [v * k for v, k in zip(values, scale.tolist(), strict=True)]
    elif scale != 1.0:
        out = [v * scale for v in values]
    else:
        out = values
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{name}: non-finite value in {out}")
    return out


def _set_position(c: pb.EgmCartesian, value: object, name: str) -> None:
    c.x, c.y, c.z = _vec(value, name, 3, 1e3)


def _set_quaternion(q: pb.EgmQuaternion, value: object, name: str) -> None:
    w, x, y, z = _vec(value, name, 4)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
        raise ValueError(f"{name}: not a unit quaternion (norm {norm:.6g})")
    q.u0, q.u1, q.u2, q.u3 = w / norm, x / norm, y / norm, z / norm


def _set_header(h: pb.EgmHeader, seqno: int, time_ms: int | None, mtype: int) -> None:
    if not 0 <= seqno < _UINT32:
        raise ValueError(f"seqno {seqno} outside uint32")
    h.seqno = seqno
    if time_ms is not None:
        if not 0 <= time_ms < _UINT32:
            raise ValueError(f"time_ms {time_ms} outside uint32")
        h.tm = time_ms
    h.mtype = mtype  # type: ignore[assignment]


def _serialize(m: pb.EgmRobot | pb.EgmSensor) -> bytes:
    try:
        return m.SerializeToString()
    except EncodeError as exc:  # pragma: no cover - all required fields are always set
        raise ValueError(str(exc)) from exc


def encode_robot(fb: RobotFeedback) -> bytes:
    """Encode robot feedback (SI) as an ``EgmRobot`` datagram with mtype ``MSGTYPE_DATA``.

    Raises:
        ValueError: wrong shapes, non-finite values, non-unit quaternion, seqno/tm out of range.
    """
    m = pb.EgmRobot()
    _set_header(m.header, fb.seqno, fb.time_ms, _DATA)
    f = m.feedBack
    f.joints.joints.extend(_vec(fb.joints, "joints", 6, _RAD))
    if fb.tcp_position is not None:
        _set_position(f.cartesian.pos, fb.tcp_position, "tcp_position")
    if fb.tcp_quaternion is not None:
        _set_quaternion(f.cartesian.orient, fb.tcp_quaternion, "tcp_quaternion")
    if fb.clock_s is not None:
        if not (math.isfinite(fb.clock_s) and fb.clock_s >= 0):
            raise ValueError(f"clock_s: {fb.clock_s}")
        usec_total = round(fb.clock_s * 1e6)
        f.time.sec, f.time.usec = divmod(usec_total, 1_000_000)
    if fb.planned_joints is not None:
        m.planned.joints.joints.extend(_vec(fb.planned_joints, "planned_joints", 6, _RAD))
    if fb.planned_position is not None:
        _set_position(m.planned.cartesian.pos, fb.planned_position, "planned_position")
    if fb.planned_quaternion is not None:
        _set_quaternion(m.planned.cartesian.orient, fb.planned_quaternion, "planned_quaternion")
    m.motorState.state = int(fb.motor_state)  # type: ignore[assignment]
    m.mciState.state = int(fb.mci_state)  # type: ignore[assignment]
    m.rapidExecState.state = int(fb.rapid_state)  # type: ignore[assignment]
    if fb.mci_convergence_met is not None:
        m.mciConvergenceMet = fb.mci_convergence_met
    if fb.measured_force is not None or fb.fc_active is not None:
        mf = m.measuredForce
        mf.SetInParent()
        if fb.fc_active is not None:
            mf.fcActive = fb.fc_active
        if fb.measured_force is not None:
            mf.force.extend(_vec(fb.measured_force, "measured_force", 6))
    if fb.utilization_rate is not None:
        if not math.isfinite(fb.utilization_rate):
            raise ValueError(f"utilization_rate: {fb.utilization_rate}")
        m.utilizationRate = fb.utilization_rate
    if fb.move_index is not None:
        m.moveIndex = fb.move_index
    if fb.test_signals is not None:
        m.testSignals.SetInParent()
        m.testSignals.signals.extend(_vec(fb.test_signals, "test_signals", None))
    if fb.collision_triggered is not None or fb.collision_quota is not None:
        ci = m.CollisionInfo
        ci.SetInParent()
        if fb.collision_triggered is not None:
            ci.collsionTriggered = fb.collision_triggered
        if fb.collision_quota is not None:
            ci.collDetQuota.extend(_vec(fb.collision_quota, "collision_quota", None))
    if fb.rapid_dnum is not None or fb.rapid_digital is not None:
        rd = m.RAPIDfromRobot
        rd.SetInParent()
        if fb.rapid_digital is not None:
            rd.digVal = fb.rapid_digital
        if fb.rapid_dnum is not None:
            rd.dnum.extend(_vec(fb.rapid_dnum, "rapid_dnum", None, limit=MAX_RAPID_VALUES))
    return _serialize(m)


def encode_sensor(cmd: SensorCommand) -> bytes:
    """Encode a sensor command (SI) as an ``EgmSensor`` datagram, mtype ``MSGTYPE_CORRECTION``.

    Joint targets go to ``planned.joints`` (deg), pose targets to ``planned.cartesian``
    (mm + quaternion), speeds to ``speedRef.joints`` (deg/s) / ``speedRef.cartesians``
    (mm/s, deg/s). ``time_ms=None`` leaves ``header.tm`` unset.

    Raises:
        ValueError: wrong shapes, non-finite values, non-unit quaternion, seqno/tm out of range.
    """
    m = pb.EgmSensor()
    _set_header(m.header, cmd.seqno, cmd.time_ms, _CORRECTION)
    if cmd.joints is not None:
        m.planned.joints.joints.extend(_vec(cmd.joints, "joints", 6, _RAD))
    if cmd.position is not None:
        _set_position(m.planned.cartesian.pos, cmd.position, "position")
    if cmd.quaternion is not None:
        _set_quaternion(m.planned.cartesian.orient, cmd.quaternion, "quaternion")
    if cmd.joint_speeds is not None:
        m.speedRef.joints.joints.extend(_vec(cmd.joint_speeds, "joint_speeds", 6, _RAD))
    if cmd.cartesian_speeds is not None:
        m.speedRef.cartesians.value.extend(
            _vec(cmd.cartesian_speeds, "cartesian_speeds", 6, _CART_SPEED_TO_EGM)
        )
    if cmd.rapid_dnum is not None or cmd.rapid_digital is not None:
        rd = m.RAPIDtoRobot
        rd.SetInParent()
        if cmd.rapid_digital is not None:
            rd.digVal = cmd.rapid_digital
        if cmd.rapid_dnum is not None:
            rd.dnum.extend(_vec(cmd.rapid_dnum, "rapid_dnum", None, limit=MAX_RAPID_VALUES))
    return _serialize(m)
