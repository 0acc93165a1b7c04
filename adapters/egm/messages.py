"""EGM messages in SI units, independent of protobuf.

These are the values the rest of forceplan works with: metres, radians, newtons, seconds,
quaternions scalar-first ``[w, x, y, z]``. Conversion to and from EGM's millimetres and degrees
happens only in :mod:`forceplan.adapters.egm.codec`.

Arrays are ``float64`` numpy arrays made read-only, so the frozen dataclasses really are
immutable. Dataclass equality is identity (``eq=False``): compare fields with numpy.

Decoders build messages with :data:`FeedbackBuilder` / :data:`CommandBuilder` and
:func:`freeze` (see there): the same objects, several times cheaper to make.
"""

from __future__ import annotations

import enum
from dataclasses import MISSING, dataclass, field, fields, make_dataclass
from typing import TYPE_CHECKING, Any, Final, TypeVar

import numpy as np
import numpy.typing as npt

__all__ = [
    "STATE_ENUMS",
    "CommandBuilder",
    "FeedbackBuilder",
    "FloatArray",
    "MciState",
    "MotorState",
    "RapidState",
    "RobotFeedback",
    "SensorCommand",
    "freeze",
]

FloatArray = npt.NDArray[np.float64]


class MotorState(enum.IntEnum):
    """``EgmMotorState.MotorStateType`` (values are the wire values)."""

    UNDEFINED = 0
    ON = 1
    OFF = 2


class MciState(enum.IntEnum):
    """``EgmMCIState.MCIStateType``: state of the EGM motion-control instruction."""

    UNDEFINED = 0
    ERROR = 1
    STOPPED = 2
    RUNNING = 3


class RapidState(enum.IntEnum):
    """``EgmRapidCtrlExecState.RapidCtrlExecStateType``: RAPID program execution."""

    UNDEFINED = 0
    STOPPED = 1
    RUNNING = 2


#: `RobotFeedback`'s state fields and the enum each holds.
STATE_ENUMS: Final = {"motor_state": MotorState, "mci_state": MciState, "rapid_state": RapidState}


@dataclass(frozen=True, slots=True, eq=False)
class RobotFeedback:
    """One ``EgmRobot`` datagram (robot -> sensor), in SI units.

    Attributes:
        seqno: the robot's ``header.seqno`` (0 at the start of a robot session).
        time_ms: the robot's ``header.tm`` in ms (its own clock), ``None`` if absent.
        joints: measured joint positions, shape (6,), rad (``feedBack.joints``).
        tcp_position: measured TCP position, shape (3,), m (``feedBack.cartesian.pos``).
        tcp_quaternion: measured TCP orientation, shape (4,), unit, ``[w, x, y, z]``.
        planned_joints: planned joint positions, shape (6,), rad.
        planned_position: planned TCP position, shape (3,), m.
        planned_quaternion: planned TCP orientation, shape (4,), ``[w, x, y, z]``.
        clock_s: ``feedBack.time`` (EgmClock) as seconds since 1970.
        motor_state, mci_state, rapid_state: controller states (UNDEFINED if absent).
        mci_convergence_met: ``mciConvergenceMet``.
        measured_force: ``measuredForce.force``, shape (6,), N and N·m.
        fc_active: ``measuredForce.fcActive`` (force control active on the controller).
        utilization_rate: ``utilizationRate`` (controller's EGM utilisation, %).
        move_index: ``moveIndex``.
        collision_triggered: ``CollisionInfo.collsionTriggered``.
        test_signals: ``testSignals.signals``, shape (k,), k <= 6.
        collision_quota: ``CollisionInfo.collDetQuota``, shape (k,), k <= 6.
        rapid_dnum: ``RAPIDfromRobot.dnum``, shape (k,), k <= 40.
        rapid_digital: ``RAPIDfromRobot.digVal``.
    """

    seqno: int
    time_ms: int | None
    joints: FloatArray
    tcp_position: FloatArray | None = None
    tcp_quaternion: FloatArray | None = None
    planned_joints: FloatArray | None = None
    planned_position: FloatArray | None = None
    planned_quaternion: FloatArray | None = None
    clock_s: float | None = None
    motor_state: MotorState = MotorState.UNDEFINED
    mci_state: MciState = MciState.UNDEFINED
    rapid_state: RapidState = RapidState.UNDEFINED
    mci_convergence_met: bool | None = None
    measured_force: FloatArray | None = None
    fc_active: bool | None = None
    utilization_rate: float | None = None
    move_index: int | None = None
    collision_triggered: bool | None = None
    test_signals: FloatArray | None = None
    collision_quota: FloatArray | None = None
    rapid_dnum: FloatArray | None = None
    rapid_digital: bool | None = None


@dataclass(frozen=True, slots=True, eq=False)
class SensorCommand:
    """One ``EgmSensor`` datagram (sensor -> robot), in SI units.

    Attributes:
        seqno: the sensor's ``header.seqno`` (0 if the sender did not set it).
        time_ms: the sensor's ``header.tm`` in ms, ``None`` if absent (abb-robot-client).
        joints: joint position target, shape (6,), rad (``planned.joints``).
        position: TCP position target, shape (3,), m (``planned.cartesian.pos``).
        quaternion: TCP orientation target, shape (4,), unit ``[w, x, y, z]``
            (``planned.cartesian.orient``, or converted from ``planned.cartesian.euler``,
            which wins if both are sent).
        joint_speeds: joint speed reference, shape (6,), rad/s (``speedRef.joints``).
        cartesian_speeds: TCP speed reference, shape (6,), m/s then rad/s
            (``speedRef.cartesians``).
        rapid_dnum: ``RAPIDtoRobot.dnum``, shape (k,), k <= 40 (passed through, no units).
        rapid_digital: ``RAPIDtoRobot.digVal``.
    """

    seqno: int
    time_ms: int | None = None
    joints: FloatArray | None = None
    position: FloatArray | None = None
    quaternion: FloatArray | None = None
    joint_speeds: FloatArray | None = None
    cartesian_speeds: FloatArray | None = None
    rapid_dnum: FloatArray | None = None
    rapid_digital: bool | None = None


_T = TypeVar("_T", RobotFeedback, SensorCommand)


def _builder(cls: type[Any]) -> type[Any]:
    """A twin of the frozen dataclass `cls` that is not frozen: the same fields, defaults and
    slots, filled by plain attribute stores. A frozen dataclass's ``__init__`` calls
    ``object.__setattr__`` for every field, five times the cost of a store (22 fields: most of
    what decoding a feedback costs); :func:`freeze` then makes the twin a `cls`."""
    spec = [
        (f.name, f.type) if f.default is MISSING else (f.name, f.type, field(default=f.default))
        for f in fields(cls)
    ]
    twin = make_dataclass(f"_{cls.__name__}Builder", spec, slots=True, eq=False)
    if vars(twin)["__slots__"] != vars(cls)["__slots__"]:  # the class switch needs one layout
        raise TypeError(f"{twin.__name__}: slots differ from {cls.__name__}")
    return twin


if TYPE_CHECKING:  # the builders take exactly the messages' arguments
    FeedbackBuilder = RobotFeedback
    CommandBuilder = SensorCommand
else:
    FeedbackBuilder = _builder(RobotFeedback)
    CommandBuilder = _builder(SensorCommand)
_FROZEN: dict[type[Any], type[Any]] = {
    FeedbackBuilder: RobotFeedback,
    CommandBuilder: SensorCommand,
}


def freeze(built: _T) -> _T:
    """The message a builder made, as its frozen class (same slots: CPython allows the switch,
    and from then on it is a plain frozen :class:`RobotFeedback` / :class:`SensorCommand`)."""
    built.__class__ = _FROZEN[type(built)]
    return built
