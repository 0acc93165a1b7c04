"""What the control core knows of a robot, whatever the wire: its state in, its target out.

Every robot link (EGM/UDP, zenoh, an in-memory test link) turns its wire's messages into a
`RobotState` and takes an `ArmTarget`; the core never sees a wire type. Times are seconds on
the robot's clock, continuous over the link's life; `epoch` counts the robot's sessions, so a
restarted robot is a new epoch, not a guess from its clock going backwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class RobotMode(StrEnum):
    """The robot controller's own motion state (EGM: the MCI state)."""

    RUNNING = "running"
    STOPPED = "stopped"
    ERROR = "error"
    UNKNOWN = "unknown"


# Final fields (read-only for mypy), not frozen: the per-cycle records (this one, ArmTarget,
# ArmState, Reference, PathSample, IkResult, StepRecord, ArmStep) are built every robot
# cycle, and a frozen dataclass sets each field by object.__setattr__ (~0.25 us a field).
@dataclass(slots=True, eq=False)
class RobotState:
    """One arm's feedback in SI.

    Attributes:
        t: robot time, s (continuous across sessions).
        epoch: robot session number, 1 for the first; a new value means the robot restarted.
        joints: measured joint angles, (6,), rad, URDF convention.
        wrench: raw F/T reading in the sensor frame, (6,), N and N·m; None when absent.
        motors_on: False when the robot reports its motors off (protective stop).
        mode: the robot's motion state.
        wrench_age: s between the F/T sample and this state (0 when the robot carries it).
        wrench_problem: why there is no wrench, when its source says (e.g. a frozen stream).
    """

    t: Final[float]
    epoch: Final[int]
    joints: Final[FloatArray]
    wrench: Final[FloatArray | None]
    motors_on: Final[bool] = True
    mode: Final[RobotMode] = RobotMode.RUNNING
    wrench_age: Final[float] = 0.0
    wrench_problem: Final[str | None] = None


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class ArmTarget:
    """The command for one arm this cycle: joints (rad) and the same target as a TCP pose.

    A link in joint mode sends `joints`/`joint_speeds`, in pose mode `position`/`quaternion`
    (scalar-first) and `cartesian_speeds` (m/s, rad/s)."""

    joints: Final[FloatArray]
    joint_speeds: Final[FloatArray | None]
    position: Final[FloatArray]
    quaternion: Final[FloatArray]
    cartesian_speeds: Final[FloatArray | None]


@dataclass(frozen=True, slots=True)
class LinkEvent:
    """Something a link saw that is not feedback: a robot session started or was lost, a
    stranger's datagram, a sequence gap. `kind` is one of the names in `LINK_EVENT_KINDS`."""

    kind: str
    detail: str
    at: float  # the link's receive clock, s


LINK_EVENT_KINDS = ("session_started", "session_lost", "foreign", "gap")
