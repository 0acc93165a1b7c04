"""The zenoh robot link's msgpack codec: round trips in SI and meaningful rejects."""

from __future__ import annotations

import math
from typing import Any

import msgpack
import numpy as np
import pytest

from forceplan.adapters.egm.messages import MciState, MotorState, RobotFeedback
from forceplan.adapters.zenoh.robot_codec import (
    LinkDecodeError,
    Target,
    decode_feedback,
    decode_target,
    encode_feedback,
    encode_target,
)


def _feedback(**over: Any) -> RobotFeedback:
    fields: dict[str, Any] = {
        "seqno": 7,
        "time_ms": 28,
        "joints": np.arange(6.0) / 10,
        "tcp_position": np.array([0.9, 0.0, 0.5]),
        "tcp_quaternion": np.array([1.0, 0.0, 0.0, 0.0]),
        "measured_force": np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.1]),
        "motor_state": MotorState.ON,
        "mci_state": MciState.RUNNING,
        "utilization_rate": 12.5,
        "collision_triggered": False,
    }
    return RobotFeedback(**{**fields, **over})


def test_feedback_round_trip() -> None:
    fb = _feedback()
    back = decode_feedback(encode_feedback(fb))
    assert back.seqno == 7 and back.time_ms == 28
    np.testing.assert_array_equal(back.joints, fb.joints)
    assert back.measured_force is not None
    np.testing.assert_array_equal(back.measured_force, fb.measured_force)
    assert back.motor_state is MotorState.ON and back.mci_state is MciState.RUNNING
    assert back.planned_joints is None and back.utilization_rate == 12.5
    assert back.collision_triggered is False


def _raw(**over: Any) -> bytes:
    message = msgpack.unpackb(encode_feedback(_feedback()))
    message.update(over)
    return bytes(msgpack.packb(message))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\xc1", "not_msgpack"),
        (msgpack.packb([1]), "wrong_type"),
        (_raw(v=2), "bad_version"),
        (_raw(joints=None), "missing_field"),
        (_raw(joints=[0.0] * 5), "wrong_length"),
        (_raw(joints=[0.0] * 5 + [math.nan]), "non_finite"),
        (_raw(joints=["a"] * 6), "wrong_type"),
        (_raw(mci_state=9), "wrong_type"),
        (_raw(seqno=-1), "wrong_type"),
        (_raw(fc_active=1), "wrong_type"),
        (_raw(utilization_rate=math.inf), "non_finite"),
        (b"\x00" * 20000, "oversized"),
    ],
)
def test_bad_feedback_has_a_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(LinkDecodeError) as info:
        decode_feedback(payload)
    assert info.value.reason == reason


def test_targets() -> None:
    joints = Target(seqno=3, joints=np.zeros(6), joint_speeds=np.ones(6))
    back = decode_target(encode_target(joints))
    assert back.seqno == 3 and back.position is None
    assert back.joint_speeds is not None
    np.testing.assert_array_equal(back.joint_speeds, np.ones(6))
    pose = Target(seqno=4, position=np.ones(3), quaternion=np.array([1.0, 0, 0, 0]))
    assert decode_target(encode_target(pose)).quaternion is not None
    with pytest.raises(ValueError, match="joints or a position"):
        encode_target(Target(seqno=0))
    with pytest.raises(ValueError, match="finite"):
        encode_target(Target(seqno=0, joints=np.full(6, np.nan)))
    half = msgpack.packb({"v": 1, "seqno": 0, "position": [0.0, 0.0, 0.0]})
    with pytest.raises(LinkDecodeError, match="together"):
        decode_target(half)
