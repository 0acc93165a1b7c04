"""The EGM/UDP robot link: the service is the EGM sensor (UDP server) for one arm."""

from __future__ import annotations

import logging
from collections.abc import Callable

from forceplan.adapters.egm.axes import from_abb_axes, to_abb_list
from forceplan.adapters.egm.codec import decode_robot_state
from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.adapters.egm.session import (
    Address,
    Dropped,
    EgmEvent,
    SensorSession,
    SequenceGap,
    SessionLost,
    SessionStarted,
)
from forceplan.adapters.egm.transport import EgmSensorEndpoint
from forceplan.service.core.robot import ArmTarget, LinkEvent, RobotState
from forceplan.service.runtime.links import (
    LinkSettings,
    RobotClock,
    register_link,
    state_from_feedback,
)

log = logging.getLogger("forceplan.link")

FOREIGN_REPORT_S = 1.0  # at most one "foreign" event a second; every datagram is counted


class EgmLink:
    """One arm over EGM: replies go to the robot's source address (see adapters.egm)."""

    def __init__(self, settings: LinkSettings) -> None:
        self._settings = settings
        self._endpoint: EgmSensorEndpoint | None = None
        self._coupled = settings.j23_coupled
        self._clock = RobotClock()
        self._foreign_reported_at: float | None = None
        self._foreign_since = 0

    @property
    def name(self) -> str:
        return f"egm://{self._settings.host}:{self._settings.port}/{self._settings.arm}"

    async def open(self) -> None:
        if self._endpoint is not None:
            return
        robot = self._settings.robot
        if robot is None or robot.port is None:
            log.info(
                "%s: robot_address %s names no port: any process there that streams like a "
                "robot while no session runs can be admitted (a session is locked to its port "
                "until it is lost); give the controller's port to pin it",
                self._settings.arm,
                "(any)" if robot is None else robot.text,
            )
        session = SensorSession(
            admit_address=None if robot is None else lambda addr: robot.admits(*addr[:2]),
            admit_after=self._settings.admit_after,
            require_ready=self._settings.admit_after > 1,
            decode=decode_robot_state,  # the daemon uses no more than the state
        )
        self._endpoint = await EgmSensorEndpoint.open(
            self._settings.host, self._settings.port, session=session
        )

    async def close(self) -> None:
        if self._endpoint is not None:
            self._endpoint.close()
            self._endpoint = None

    async def next_state(self, timeout: float | None) -> RobotState | None:
        feedback = await self._open_endpoint().next_feedback(timeout)
        return None if feedback is None else self._state(feedback)

    def take_state(self) -> RobotState | None:
        feedback = self._open_endpoint().take_feedback()
        return None if feedback is None else self._state(feedback)

    def on_arrival(self, hook: Callable[[], None] | None) -> None:
        self._open_endpoint().on_feedback = hook

    def _open_endpoint(self) -> EgmSensorEndpoint:
        if self._endpoint is None:
            raise RuntimeError(f"{self.name}: link not open")
        return self._endpoint

    def _state(self, feedback: RobotFeedback) -> RobotState:
        joints = from_abb_axes(feedback.joints, j23_coupled=True) if self._coupled else None
        epoch = self._open_endpoint().session.sessions
        t = self._clock.seconds(feedback.time_ms, epoch)
        return state_from_feedback(feedback, t, epoch, joints)

    def send(self, target: ArmTarget) -> bool:
        if self._endpoint is None:
            return False
        if self._settings.command_mode == "pose":
            return self._endpoint.send_command(
                position=target.position,
                quaternion=target.quaternion,
                cartesian_speeds=target.cartesian_speeds,
            )
        speeds = target.joint_speeds
        return self._endpoint.send_command(
            joints=to_abb_list(target.joints, j23_coupled=self._coupled),
            joint_speeds=None if speeds is None else to_abb_list(speeds, j23_coupled=self._coupled),
        )

    def take_events(self) -> list[LinkEvent]:
        if self._endpoint is None or not self._endpoint.events:
            return []
        events = [e for e in map(self._event, self._endpoint.events) if e is not None]
        self._endpoint.events.clear()
        return events

    def _event(self, event: EgmEvent) -> LinkEvent | None:
        at = (self._endpoint.session.last_feedback_at if self._endpoint else None) or 0.0
        if isinstance(event, SessionStarted):
            detail = f"{event.reason} session from {_where(event.addr)}"
            return LinkEvent("session_started", detail, event.now)
        if isinstance(event, SessionLost):
            detail = f"{_where(event.addr)} silent for {event.silent_for:.3f} s"
            return LinkEvent("session_lost", detail, at)
        if isinstance(event, SequenceGap):
            return LinkEvent("gap", f"{event.missing} robot datagram(s) missing", at)
        if isinstance(event, Dropped):
            return self._foreign(event, at)
        return None

    def _foreign(self, event: Dropped, at: float) -> LinkEvent | None:
        self._foreign_since += 1
        last = self._foreign_reported_at
        if last is not None and at - last < FOREIGN_REPORT_S:
            return None
        self._foreign_reported_at = at
        count, self._foreign_since = self._foreign_since, 0
        where = "?" if event.addr is None else _where(event.addr)
        detail = f"{count} datagram(s) from {where} dropped ({event.reason}: {event.detail})"
        return LinkEvent("foreign", detail, at)

    def drops(self) -> dict[str, int]:
        endpoint = self._endpoint
        if endpoint is None:
            return {}
        counts = dict(endpoint.drops)
        extra = {
            "sequence_gap": endpoint.session.gaps,
            "not_stepped": endpoint.superseded,
            "events_overflowed": endpoint.events_overflowed,
            "kernel": endpoint.kernel_drops() or 0,
        }
        counts.update({reason: n for reason, n in extra.items() if n})
        return counts

    def arrival_time(self) -> float | None:
        return None if self._endpoint is None else self._endpoint.latest_arrival_perf

    def kernel_arrival_time(self) -> float | None:
        return None if self._endpoint is None else self._endpoint.latest_kernel_arrival


def _where(addr: Address) -> str:
    return f"{addr[0]}:{addr[1]}"


register_link("egm", EgmLink)
