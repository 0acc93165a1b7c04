"""Robot links: how the daemon talks to one arm, chosen by name in config.

A link delivers robot feedback (SI, `forceplan.adapters.egm.RobotFeedback`, whatever the wire) and
sends targets. The control cycle only sees this interface; EGM/UDP and zenoh are two
implementations registered in `LINKS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from forceplan.adapters.egm.messages import RobotFeedback

FloatArray = NDArray[np.float64]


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


class RobotLink(Protocol):
    """One arm's connection. `open`/`close` are idempotent; nothing here raises on bad input
    from the wire: it is counted in `drops` and the caller sees only valid feedback."""

    @property
    def name(self) -> str: ...

    async def open(self) -> None: ...

    async def close(self) -> None: ...

    async def next_feedback(self, timeout: float | None) -> RobotFeedback | None:
        """The newest feedback not yet returned, or None after `timeout` seconds."""
        ...

    def send_joint_target(self, joints: FloatArray, joint_speeds: FloatArray | None) -> bool:
        """Send a joint target (rad) with optional speed feed-forward (rad/s).
        False when no robot session is up yet (nothing sent)."""
        ...

    def send_pose_target(
        self, position: FloatArray, quaternion: FloatArray, cartesian_speeds: FloatArray | None
    ) -> bool:
        """Send a TCP pose target (m, [w, x, y, z]) with optional speeds (m/s, rad/s)."""
        ...

    def drops(self) -> dict[str, int]:
        """Counted rejects by reason."""
        ...

    def arrival_time(self) -> float | None:
        """`time.perf_counter()` at which the newest returned feedback arrived."""
        ...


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
