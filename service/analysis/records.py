"""What a recording holds: the per-cycle record and the event, their topics and units."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

__all__ = [
    "EVENTS_TOPIC",
    "META_TOPIC",
    "UNITS",
    "VECTOR_FIELDS",
    "CycleRecord",
    "Event",
    "cycle_topic",
]

META_TOPIC: Final = "/meta"
EVENTS_TOPIC: Final = "/events"


def cycle_topic(arm: str) -> str:
    """The channel (topic) of an arm's cycle records."""
    return f"/{arm}/cycle"


@dataclass(frozen=True, slots=True)
class CycleRecord:
    """One control step of one arm. SI units; positions are the TCP in the world frame."""

    t: float  # robot time, s
    arm: str
    state: str  # supervisor state name
    q: list[float]  # rad, measured joints (6)
    q_d: list[float]  # rad, commanded joints (6)
    x: list[float]  # m, measured TCP position (3)
    x_0: list[float]  # m, nominal trajectory (3)
    x_d: list[float]  # m, commanded reference x_0 + x_f (3)
    f: list[float]  # N, processed force in the task frame (3)
    f_d: list[float]  # N, desired force in the task frame (3)
    e_f: list[float]  # N, f_d − f (3)
    x_f: list[float]  # m, force correction (3)
    outer: bool  # True if the outer (force/motion) law ran this step
    latency_s: float  # s, feedback received → command sent (wall clock)
    extra: dict[str, float] = field(default_factory=dict)  # optional named scalars


@dataclass(frozen=True, slots=True)
class Event:
    """A recorded event."""

    t: float
    arm: str
    kind: str
    detail: str


#: Vector fields of a cycle, in record order, and their width.
VECTOR_FIELDS: Final[dict[str, int]] = {
    "q": 6,
    "q_d": 6,
    "x": 3,
    "x_0": 3,
    "x_d": 3,
    "f": 3,
    "f_d": 3,
    "e_f": 3,
    "x_f": 3,
}

UNITS: Final[dict[str, str]] = {
    "t": "s",
    "q": "rad",
    "q_d": "rad",
    "x": "m",
    "x_0": "m",
    "x_d": "m",
    "f": "N",
    "f_d": "N",
    "e_f": "N",
    "x_f": "m",
    "latency_s": "s",
}
