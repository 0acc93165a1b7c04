"""The zenoh robot link's payloads: `forceplan.adapters.egm.RobotFeedback` and targets as msgpack.

Same SI fields as the EGM codec produces, version field `v`. Decoding checks meaning, not only
structure (lengths, finiteness, enum values, unit quaternions left to the caller), and raises
only `LinkDecodeError(reason, detail)` with short stable reasons like EGM's: `not_msgpack`,
`wrong_type`, `bad_version`, `missing_field`, `wrong_length`, `non_finite`, `oversized`.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np

from forceplan.adapters.egm.messages import STATE_ENUMS, FloatArray, RobotFeedback, SensorCommand
from forceplan.adapters.zenoh._typed import packb, unpackb

LINK_VERSION: Final = 1
MAX_PAYLOAD: Final = 16 * 1024

# field -> allowed lengths (None: any up to the bound given)
_FEEDBACK_ARRAYS: Final[dict[str, tuple[int, ...]]] = {
    "joints": (6,),
    "tcp_position": (3,),
    "tcp_quaternion": (4,),
    "planned_joints": (6,),
    "planned_position": (3,),
    "planned_quaternion": (4,),
    "measured_force": (6,),
    "test_signals": tuple(range(7)),
    "collision_quota": tuple(range(7)),
    "rapid_dnum": tuple(range(41)),
}
_TARGET_ARRAYS: Final[dict[str, tuple[int, ...]]] = {
    "joints": (6,),
    "joint_speeds": (6,),
    "position": (3,),
    "quaternion": (4,),
    "cartesian_speeds": (6,),
}
_BOOLS: Final = ("mci_convergence_met", "fc_active", "collision_triggered", "rapid_digital")
_FLOATS: Final = ("clock_s", "utilization_rate")
_INTS: Final = ("time_ms", "move_index")


class LinkDecodeError(ValueError):
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def _list(value: FloatArray | None) -> list[float] | None:
    return None if value is None else [float(v) for v in value]


def encode_feedback(fb: RobotFeedback) -> bytes:
    message: dict[str, Any] = {"v": LINK_VERSION, "seqno": fb.seqno}
    for name in _FEEDBACK_ARRAYS:
        message[name] = _list(getattr(fb, name))
    for name in STATE_ENUMS:
        message[name] = int(getattr(fb, name))
    for name in (*_BOOLS, *_FLOATS, *_INTS):
        message[name] = getattr(fb, name)
    return packb(message)


def decode_feedback(payload: bytes) -> RobotFeedback:
    message = _map(payload)
    fields: dict[str, Any] = {"seqno": _int(message, "seqno", required=True)}
    for name, lengths in _FEEDBACK_ARRAYS.items():
        fields[name] = _array(message, name, lengths, required=name == "joints")
    for name, enum in STATE_ENUMS.items():
        raw = message.get(name, 0)
        try:
            fields[name] = enum(raw)
        except ValueError:
            raise LinkDecodeError("wrong_type", f"{name}={raw!r} is no {enum.__name__}") from None
    for name in _BOOLS:
        raw = message.get(name)
        if raw is not None and not isinstance(raw, bool):
            raise LinkDecodeError("wrong_type", f"{name} must be bool or nil")
        fields[name] = raw
    for name in _FLOATS:
        fields[name] = _float(message, name)
    for name in _INTS:
        fields[name] = _int(message, name)
    return RobotFeedback(**fields)


#: What the daemon sends: a `SensorCommand` of which the seqno and the motion targets travel
#: (`_TARGET_ARRAYS`; time_ms and the RAPID fields do not), decoded as the one the sim accepts.
Target = SensorCommand


def encode_target(target: Target) -> bytes:
    """Raises ValueError for a target that is empty, the wrong shape or not finite."""
    message: dict[str, Any] = {"v": LINK_VERSION, "seqno": target.seqno}
    for name, (length,) in _TARGET_ARRAYS.items():
        value = getattr(target, name)
        if value is not None:
            array = np.asarray(value, dtype=np.float64)
            if array.shape != (length,) or not np.all(np.isfinite(array)):
                raise ValueError(f"target {name} must be {length} finite values")
        message[name] = _list(value)
    if target.joints is None and target.position is None:
        raise ValueError("a target needs joints or a position")
    return packb(message)


def decode_target(payload: bytes) -> Target:
    message = _map(payload)
    # Any: each key is one of Target's array fields (mypy cannot tell from the dict)
    arrays: dict[str, Any] = {
        n: _array(message, n, lengths) for n, lengths in _TARGET_ARRAYS.items()
    }
    if arrays["joints"] is None and arrays["position"] is None:
        raise LinkDecodeError("missing_field", "a target needs joints or a position")
    if (arrays["position"] is None) != (arrays["quaternion"] is None):
        raise LinkDecodeError("missing_field", "position and quaternion go together")
    return Target(seqno=_int(message, "seqno", required=True) or 0, **arrays)


def _map(payload: bytes) -> dict[str, Any]:
    if len(payload) > MAX_PAYLOAD:
        raise LinkDecodeError("oversized", f"{len(payload)} bytes > {MAX_PAYLOAD}")
    try:
        message = unpackb(payload)
    except Exception as exc:  # msgpack raises several unrelated types
        raise LinkDecodeError("not_msgpack", type(exc).__name__) from exc
    if not isinstance(message, dict):
        raise LinkDecodeError("wrong_type", f"expected a map, got {type(message).__name__}")
    if message.get("v") != LINK_VERSION:
        raise LinkDecodeError("bad_version", f"v={message.get('v')!r}, expected {LINK_VERSION}")
    return message


def _array(
    message: dict[str, Any], name: str, lengths: tuple[int, ...], *, required: bool = False
) -> FloatArray | None:
    raw = message.get(name)
    if raw is None:
        if required:
            raise LinkDecodeError("missing_field", name)
        return None
    if not isinstance(raw, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in raw
    ):
        raise LinkDecodeError("wrong_type", f"{name} must be a list of numbers")
    if len(raw) not in lengths:
        raise LinkDecodeError("wrong_length", f"{name} has {len(raw)} values")
    array = np.array(raw, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise LinkDecodeError("non_finite", name)
    array.setflags(write=False)
    return array


def _float(message: dict[str, Any], name: str) -> float | None:
    raw = message.get(name)
    if raw is None:
        return None
    if not isinstance(raw, int | float) or isinstance(raw, bool):
        raise LinkDecodeError("wrong_type", f"{name} must be a number")
    if not np.isfinite(raw):
        raise LinkDecodeError("non_finite", name)
    return float(raw)


def _int(message: dict[str, Any], name: str, *, required: bool = False) -> int | None:
    raw = message.get(name)
    if raw is None:
        if required:
            raise LinkDecodeError("missing_field", name)
        return None
    if not isinstance(raw, int) or isinstance(raw, bool) or raw < 0:
        raise LinkDecodeError("wrong_type", f"{name} must be a non-negative int")
    return raw
