"""Property tests: decoders either return a valid, finite message or raise EgmDecodeError;
sessions never raise and count every drop."""

from __future__ import annotations

import math
import struct
from typing import TypeVar

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forceplan.adapters.egm import (
    Dropped,
    Duplicate,
    EgmDecodeError,
    FeedbackReceived,
    Reordered,
    RobotFeedback,
    RobotSession,
    SensorCommand,
    SensorSession,
    SequenceGap,
    SessionStarted,
    Stale,
    decode_robot,
    decode_sensor,
    encode_robot,
    encode_sensor,
)
from forceplan.adapters.egm.messages import FloatArray
from tests.assertions import assert_close

T = TypeVar("T")
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(-1e6, 1e6, allow_nan=False)
weird = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0, 5e-324])


def unit_quaternion(v: list[float]) -> FloatArray:
    a = np.array(v, dtype=np.float64) + np.array([1e-3, 0, 0, 0])
    out: FloatArray = a / np.linalg.norm(a)
    return out


def vec(n: int, lo: int | None = None) -> st.SearchStrategy[FloatArray]:
    """Finite float vectors of exactly n values (or lo..n values)."""
    return st.lists(finite, min_size=n if lo is None else lo, max_size=n).map(
        lambda v: np.array(v, dtype=np.float64)
    )


def maybe(s: st.SearchStrategy[T]) -> st.SearchStrategy[T | None]:
    return st.none() | s


quaternions = st.lists(st.floats(0, 1), min_size=4, max_size=4).map(unit_quaternion)


@st.composite
def feedbacks(draw: st.DrawFn) -> RobotFeedback:
    return RobotFeedback(
        seqno=draw(st.integers(0, 2**32 - 1)),
        time_ms=draw(maybe(st.integers(0, 2**32 - 1))),
        joints=draw(vec(6)),
        tcp_position=draw(maybe(vec(3))),
        tcp_quaternion=draw(maybe(quaternions)),
        measured_force=draw(maybe(vec(6))),
        fc_active=draw(maybe(st.booleans())),
        utilization_rate=draw(maybe(finite)),
        test_signals=draw(maybe(vec(6, 1))),
        rapid_dnum=draw(maybe(vec(40, 1))),
    )


@st.composite
def commands(draw: st.DrawFn) -> SensorCommand:
    return SensorCommand(
        seqno=draw(st.integers(0, 2**32 - 1)),
        time_ms=draw(maybe(st.integers(0, 2**32 - 1))),
        joints=draw(maybe(vec(6))),
        position=draw(maybe(vec(3))),
        quaternion=draw(maybe(quaternions)),
        joint_speeds=draw(maybe(vec(6))),
        cartesian_speeds=draw(maybe(vec(6))),
    )


def check_finite(obj: RobotFeedback | SensorCommand) -> None:
    for name in obj.__slots__:
        v = getattr(obj, name)
        if isinstance(v, np.ndarray):
            assert np.isfinite(v).all(), name
            assert v.ndim == 1 and v.size <= 40
        elif isinstance(v, float):
            assert math.isfinite(v), name
    for name in ("tcp_quaternion", "planned_quaternion", "quaternion"):
        q = getattr(obj, name, None)
        if q is not None:
            assert abs(np.linalg.norm(q) - 1) < 1e-9
    for name in ("joints", "planned_joints", "joint_speeds", "cartesian_speeds", "measured_force"):
        v = getattr(obj, name, None)
        if v is not None:
            assert v.shape == (6,), name


def decode_or_reject(data: bytes) -> None:
    for fn in (decode_robot, decode_sensor):
        try:
            msg = fn(data)
        except EgmDecodeError as exc:
            assert exc.reason and isinstance(exc.reason, str)
        else:
            check_finite(msg)


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    """A valid datagram of either direction, then one or more mutations."""
    base = draw(feedbacks().map(encode_robot) | commands().map(encode_sensor))
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "truncate", "insert", "delete", "double"]))
        if op == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "truncate":
            data = data[: draw(st.integers(0, len(data)))]
        elif op == "insert":
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete" and data:
            i = draw(st.integers(0, len(data) - 1))
            del data[i : i + draw(st.integers(1, 8))]
        elif op == "double":
            # overwrite an 8-byte window after a fixed64 tag (wire type 1) with a weird double
            tags = [i for i, b in enumerate(data[:-8]) if b & 7 == 1]
            if tags:
                i = draw(st.sampled_from(tags)) + 1
                data[i : i + 8] = struct.pack("<d", draw(weird | finite))
    return bytes(data)


@SETTINGS
@given(st.binary(max_size=600))
def test_random_bytes(data: bytes) -> None:
    decode_or_reject(data)


@SETTINGS
@given(mutated())
def test_mutated_datagrams(data: bytes) -> None:
    decode_or_reject(data)


@SETTINGS
@given(feedbacks())
def test_robot_round_trip_property(fb: RobotFeedback) -> None:
    out = decode_robot(encode_robot(fb))
    assert out.seqno == fb.seqno and out.time_ms == fb.time_ms
    assert_close(out.joints, fb.joints, rtol=1e-12, atol=1e-12)
    if fb.measured_force is not None:
        np.testing.assert_array_equal(out.measured_force, fb.measured_force)


@SETTINGS
@given(commands())
def test_sensor_round_trip_property(cmd: SensorCommand) -> None:
    out = decode_sensor(encode_sensor(cmd))
    assert out.seqno == cmd.seqno
    for name in ("joints", "position", "quaternion", "joint_speeds", "cartesian_speeds"):
        a, b = getattr(out, name), getattr(cmd, name)
        assert (a is None) == (b is None)
        if a is not None:
            assert_close(a, b, rtol=1e-12, atol=1e-9)


ADDRS = [("127.0.0.1", 50000), ("127.0.0.1", 50001), ("10.0.0.3", 6511)]


@SETTINGS
@given(
    st.lists(
        st.tuples(
            st.sampled_from(ADDRS),
            st.one_of(
                st.binary(max_size=64),
                mutated(),
                st.integers(0, 40),  # a valid feedback with this seqno offset
            ),
            st.floats(0, 0.6),
        ),
        max_size=40,
    )
)
def test_sessions_never_raise_and_count_drops(
    script: list[tuple[tuple[str, int], bytes | int, float]],
) -> None:
    sensor, robot = SensorSession(), RobotSession()
    producer = RobotSession()
    now = 0.0
    dropped = 0
    for addr, item, dt in script:
        now += dt
        if isinstance(item, int):
            producer._seqno = item
            data = producer.build_feedback(
                now, joints=np.zeros(6), tcp_position=None, tcp_quaternion=None
            )
        else:
            data = item
        events = sensor.receive_datagram(data, addr, now)
        assert events
        for ev in events:
            assert isinstance(
                ev,
                SessionStarted
                | FeedbackReceived
                | Dropped
                | SequenceGap
                | Duplicate
                | Reordered
                | Stale,
            )
            if isinstance(ev, Dropped | Duplicate | Reordered | Stale):
                dropped += 1
        robot.receive_datagram(data, addr, now)
    assert sum(sensor.drops.values()) == dropped
