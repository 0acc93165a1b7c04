"""Robot links: how the daemon talks to one arm, chosen by name in config.

A link delivers robot feedback (SI, `forceplan.adapters.egm.RobotFeedback`, whatever the wire) and
sends targets. The control cycle only sees this interface; EGM/UDP and zenoh are two
implementations registered in `LINKS`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from forceplan.adapters.cellfile import RobotAddress
from forceplan.adapters.egm.messages import MciState, MotorState, RobotFeedback
from forceplan.service.core.robot import ArmTarget, LinkEvent, RobotMode, RobotState

FloatArray = NDArray[np.float64]
UINT32_MS = 2**32
CYCLE_S = 0.004


@dataclass(frozen=True)
class LinkSettings:
    """Where one arm's link listens or connects. Fields a transport does not use are ignored."""

    cell: str
    arm: str
    host: str
    port: int
    zenoh_endpoints: tuple[str, ...] = ()
    zenoh_config_path: str | None = None
    j23_coupled: bool = False  # EGM only: the robot speaks ABB axis angles (axes.py)
    robot: RobotAddress | None = None  # EGM only: who may be the robot (None: anyone)
    admit_after: int = 1  # EGM only: plausible feedbacks in a row before a session opens
    command_mode: str = "joint"  # "joint" or "pose": which half of an ArmTarget is sent


class RobotLink(Protocol):
    """One arm's connection. `open`/`close` are idempotent; nothing here raises on bad input
    from the wire: it is counted in `drops` and the caller sees only valid states."""

    @property
    def name(self) -> str: ...

    async def open(self) -> None: ...

    async def close(self) -> None: ...

    async def next_state(self, timeout: float | None) -> RobotState | None:
        """The newest robot state not yet returned, or None after `timeout` seconds."""
        ...

    def send(self, target: ArmTarget) -> bool:
        """Send the target (joint or pose half, by `LinkSettings.command_mode`). False when no
        robot session is up (nothing sent)."""
        ...

    def take_events(self) -> list[LinkEvent]:
        """Session events since the last call, oldest first."""
        ...

    def drops(self) -> dict[str, int]:
        """Counted rejects and losses by reason."""
        ...

    def arrival_time(self) -> float | None:
        """`time.perf_counter()` at which the newest returned state arrived."""
        ...


@runtime_checkable
class HookedLink(Protocol):
    """A link that says when a state arrives, so the daemon steps from the socket's callback
    instead of waking its loop's task for it (EGM and zenoh; `next_state` still works)."""

    def take_state(self) -> RobotState | None:
        """The newest state not yet returned (by this or `next_state`), or None: no wait."""
        ...

    def on_arrival(self, hook: Callable[[], None] | None) -> None:
        """Call `hook` (on the loop's thread) whenever a new state has arrived; None: stop."""
        ...


@runtime_checkable
class KernelStampedLink(Protocol):
    """A link that knows when its newest state reached the socket, by the kernel (EGM)."""

    def kernel_arrival_time(self) -> float | None:
        """The kernel's receive time of the newest returned state, on `arrival_time`'s clock
        (CLOCK_MONOTONIC); None where the OS does not stamp."""
        ...


def newest_arrival(links: Iterable[RobotLink]) -> float | None:
    """The latest of the links' arrival times (None before any arrival)."""
    return max((a for a in (link.arrival_time() for link in links) if a is not None), default=None)


class RobotClock:
    """A robot's uint32 millisecond clock as continuous seconds over the link's life.

    A uint32 wrap continues; a new session (epoch) continues one cycle after the last time
    seen, wherever the new session's clock starts."""

    def __init__(self) -> None:
        self._last_ms: int | None = None
        self._offset_ms = 0
        self._epoch = 0
        self._fallback_cycles = 0

    def seconds(self, time_ms: int | None, epoch: int) -> float:
        if time_ms is None:  # a robot without tm: count cycles
            self._fallback_cycles += 1
            return self._fallback_cycles * CYCLE_S
        if self._last_ms is not None:
            if epoch != self._epoch:
                self._offset_ms += self._last_ms - time_ms + round(CYCLE_S * 1000)
            elif time_ms < self._last_ms and self._last_ms - time_ms > UINT32_MS // 2:
                self._offset_ms += UINT32_MS
        self._epoch = epoch
        self._last_ms = time_ms
        return (time_ms + self._offset_ms) / 1000.0


_MODES = {
    MciState.RUNNING: RobotMode.RUNNING,
    MciState.STOPPED: RobotMode.STOPPED,
    MciState.ERROR: RobotMode.ERROR,
}


def state_from_feedback(
    feedback: RobotFeedback, t: float, epoch: int, joints: FloatArray | None = None
) -> RobotState:
    """The core's view of an EGM-shaped feedback (the EGM and zenoh links both carry one);
    `joints` replaces the feedback's (a link that converts them at the wire)."""
    return RobotState(
        t=t,
        epoch=epoch,
        joints=feedback.joints if joints is None else joints,
        wrench=feedback.measured_force,
        motors_on=feedback.motor_state is not MotorState.OFF,
        mode=_MODES.get(feedback.mci_state, RobotMode.UNKNOWN),
    )


LinkFactory = Callable[[LinkSettings], RobotLink]
LINKS: dict[str, LinkFactory] = {}


def register_link(name: str, factory: LinkFactory) -> None:
    LINKS[name] = factory


class UnknownLinkError(ValueError):
    pass


def make_link(transport: str, settings: LinkSettings) -> RobotLink:
    """Build the link named `transport`, importing its module lazily."""
    if transport not in LINKS:
        _import_builtin(transport)
    try:
        factory = LINKS[transport]
    except KeyError:
        known = ", ".join(sorted(LINKS)) or "none"
        raise UnknownLinkError(f"unknown robot link {transport!r} (known: {known})") from None
    return factory(settings)


def _import_builtin(transport: str) -> None:
    # Built-in links register themselves on import; import failures become one clear error.
    modules = {
        "egm": "forceplan.service.runtime.link_egm",
        "zenoh": "forceplan.service.runtime.link_zenoh",
    }
    module = modules.get(transport)
    if module is None:
        return
    try:
        __import__(module)
    except ImportError as exc:
        raise UnknownLinkError(f"robot link {transport!r} could not be loaded: {exc}") from exc
