"""The robot side's transport interface and its registry (chosen by name: `--transport egm`).

A transport carries each arm's feedback out and the sensor's newest command in, on one channel
per arm. It never raises on bad input: bad datagrams are counted in `drops` and ignored.
New transports (e.g. zenoh) implement `RobotTransport` and register a factory here; they are
imported lazily so a missing optional dependency only fails when that transport is chosen.
"""

from __future__ import annotations

import importlib
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

from sim_robot.arm import ArmFeedback
from sim_robot.config import SimFile
from sim_robot.motion import Command


@dataclass(frozen=True)
class Endpoint:
    host: str
    port: int


@dataclass(frozen=True)
class Received:
    """`replied[i]`: a datagram arrived on arm i's channel; `commands[i]`: newest valid one."""

    replied: list[bool]
    commands: list[Command | None]


class RobotTransport(Protocol):
    def fileno_list(self) -> list[int]:
        """Descriptors to wait on (readable = something to `poll`)."""
        ...

    def send(self, arm: int, fb: ArmFeedback, now: float, utilization: float) -> None:
        """Send one arm's feedback for simulated time `now`."""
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
    "egm": ("sim_robot.egm_robot", "EgmUdpTransport"),
    "zenoh": ("sim_robot.zenoh_robot", "ZenohRobotTransport"),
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
