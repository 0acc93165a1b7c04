"""What a running daemon offers to remote clients (zenoh queryables, CLI clients).

The daemon implements `ControlApi`; transports (zenoh today) only translate requests into
these calls. A refused command raises `CommandRejected` and changes nothing.
"""

from __future__ import annotations

from typing import Any, Protocol

from forceplan.service.core.cycle import CommandRefused

CommandRejected = CommandRefused  # the name remote code has always used


class ControlApi(Protocol):
    """Commands a daemon accepts. All run on the daemon's event loop thread."""

    def status(self) -> dict[str, Any]:
        """A msgpack-able snapshot: state per arm, task name, counters, faults."""
        ...

    def start_task(self) -> None:
        """Start (or restart) the loaded task from idle/done. Refused while faulted."""
        ...

    def stop(self) -> None:
        """Retract and stop the task; the robot is left holding."""
        ...

    def pause(self) -> None:
        """Freeze the task time and hold the current reference (force law keeps running)."""
        ...

    def resume(self) -> None:
        """Continue a paused task."""
        ...

    def tare(self) -> None:
        """Zero the force sensor. Refused while in contact."""
        ...

    def set_force(self, newtons: float) -> None:
        """Override the desired normal force. Refused unless it pushes (above the contact
        threshold) and stays the setpoint margin below the force limit."""
        ...

    def load_task(self, toml: str) -> None:
        """Replace [task] (and [controller]) from an experiment-file text. Refused unless
        idle/done, or when it tries to change [cell] or [safety]; never starts by itself."""
        ...
