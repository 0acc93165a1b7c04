"""What a running daemon offers to remote clients (zenoh queryables, CLI clients).

The daemon implements `ControlApi`; transports (zenoh today) only translate requests into
these calls. A refused command raises `CommandRejected` and changes nothing.
"""

from __future__ import annotations

from typing import Any, Protocol


class CommandRejected(Exception):  # noqa: N818 (a refusal, not an error)
    """A command was refused; `reason` says why in words an operator understands."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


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
        """Override the desired normal force. Refused beyond the configured force limit."""
        ...

    def load_task(self, toml_text: str) -> None:
        """Replace the task from an experiment-file text. Refused unless idle/done."""
        ...
