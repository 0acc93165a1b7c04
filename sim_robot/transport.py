"""The robot side's transport interface and its registry (chosen by name: `--transport egm`).

A transport carries each arm's feedback out and the sensor's newest command in, on one channel
per arm. It never raises on bad input: bad datagrams are counted in `drops` and ignored.
New transports (e.g. zenoh) implement `RobotTransport` and register a factory here; they are
imported lazily so a missing optional dependency only fails when that transport is chosen.
"""

from __future__ import annotations

import importlib
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from forceplan.adapters.egm.messages import MciState, MotorState, RapidState
from forceplan.sim_robot.arm import ArmFeedback
from forceplan.sim_robot.config import SimFile
from forceplan.sim_robot.motion import Command, Mci

_MCI = {Mci.ERROR: MciState.ERROR, Mci.STOPPED: MciState.STOPPED, Mci.RUNNING: MciState.RUNNING}


def feedback_fields(fb: ArmFeedback, utilization: float) -> dict[str, Any]:
    """One arm's feedback as `adapters.egm.RobotFeedback` fields (SI), without seqno and tm,
    which each transport's session assigns."""
    return {
        "joints": fb.joints,
        "tcp_position": fb.tcp_position,
        "tcp_quaternion": fb.tcp_quaternion,
        "planned_joints": fb.planned_joints,
        "planned_position": fb.planned_position,
        "planned_quaternion": fb.planned_quaternion,
        "motor_state": MotorState.ON if fb.motors_on else MotorState.OFF,
        "mci_state": _MCI[fb.mci],
        "rapid_state": RapidState.RUNNING if fb.motors_on else RapidState.STOPPED,
        "mci_convergence_met": fb.converged,
        "measured_force": np.asarray(fb.measured_force, dtype=np.float64),
        "fc_active": False,
        "utilization_rate": utilization,
        "collision_triggered": fb.collision,
    }


@dataclass(frozen=True)
class Endpoint:
    host: str
    port: int


@dataclass(frozen=True)
class Received:
    """`replied[i]`: a datagram arrived on arm i's channel; `commands[i]`: newest valid one;
    `arrivals`: (arm, monotonic time it arrived) per replying datagram, when the transport
    knows it (else empty, and the reader takes the time of the poll)."""

    replied: list[bool]
    commands: list[Command | None]
    arrivals: list[tuple[int, float]] = field(default_factory=list)


class RobotTransport(Protocol):
    def fileno_list(self) -> list[int]:
        """Descriptors to wait on (readable = something to `poll`)."""
        ...

    def send(self, arm: int, fb: ArmFeedback, now: float, utilization: float) -> float | None:
        """Send one arm's feedback for simulated time `now`; returns the monotonic time (s)
        just before the datagram was handed to the network (None if unknown)."""
        ...

    def poll(self, now: float) -> Received:
        """Drain everything queued, without blocking; the newest valid command per arm wins."""
        ...

    def restart(self, arm: int) -> None:
        """A new session on this arm's channel (seqno back to 0)."""
        ...

    def describe(self) -> list[str]: ...

    @property
    def drops(self) -> Counter[str]: ...

    def close(self) -> None:
        """Idempotent."""
        ...


class TransportError(Exception):
    """The transport cannot be opened (unknown name, bind failure, missing dependency)."""


_REGISTRY = {
    "egm": ("forceplan.sim_robot.egm_robot", "EgmUdpTransport"),
    "zenoh": ("forceplan.sim_robot.zenoh_robot", "ZenohRobotTransport"),
}


def open_transport(name: str, cfg: SimFile, sensors: list[Endpoint]) -> RobotTransport:
    try:
        module, cls = _REGISTRY[name]
    except KeyError:
        raise TransportError(f"unknown transport {name!r} (known: {sorted(_REGISTRY)})") from None
    try:
        factory = getattr(importlib.import_module(module), cls)
    except ImportError as exc:
        raise TransportError(f"transport {name!r} unavailable: {exc}") from exc
    transport: RobotTransport = factory(cfg, sensors)
    return transport
