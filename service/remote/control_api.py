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

    def identify_load(self, tilt: float | None = None) -> None:
        """Identify the tool's load (mass, centre of mass, sensor bias): turn the tool about
        its TCP through seven orientations tilted by `tilt` rad (default 35°) and a check
        one, at rest in each, then fit. Refused unless every arm is idle or done, and for a
        cooperative task. The result is in `status` (per arm, `load`) once done; a poorly
        excited fit faults the arm and changes nothing."""
        ...

    def load_task(self, toml: str) -> None:
        """Replace [task] (and [controller]) from an experiment-file text. Refused unless
        idle/done, or when it tries to change [cell] or [safety]; never starts by itself."""
        ...
