"""The zenoh robot link: feedback in on `forceplan/<cell>/<arm>/robot/feedback`, targets out on
`.../robot/target`, msgpack (forceplan.adapters.zenoh.robot_codec).

Like EGM, the service side listens on `tcp/<host>:<port>` (from `LinkSettings`) and the robot
connects to it; with `zenoh_endpoints` set it connects there instead (e.g. a router). Feedback
is decoded on the zenoh thread and handed to the loop with `call_soon_threadsafe` into a
latest-value slot (newest wins). The session is up once valid feedback has arrived; a robot
that restarts (seqno back to 0) starts a new session, an older seqno is dropped as `stale`.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import Counter
from collections.abc import Callable

import zenoh

from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh._typed import close_session, undeclare
from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.adapters.zenoh.robot_codec import (
    LinkDecodeError,
    Target,
    decode_feedback,
    encode_target,
)
from forceplan.service.core.robot import ArmTarget, LinkEvent, RobotState
from forceplan.service.runtime.links import (
    LinkSettings,
    RobotClock,
    register_link,
    state_from_feedback,
)

_MSGPACK = zenoh.Encoding("application/msgpack")


class ZenohLink:
    def __init__(self, settings: LinkSettings) -> None:
        self._settings = settings
        self._session: zenoh.Session | None = None
        self._subscriber: zenoh.Subscriber[None] | None = None
        self._publisher: zenoh.Publisher | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._drops: Counter[str] = Counter()
        self._latest: RobotFeedback | None = None
        self._returned: RobotFeedback | None = None
        self._fresh = asyncio.Event()
        self._last_seqno: int | None = None
        self._seqno = 0
        self.arrival: float | None = None
        self._epoch = 0
        self._clock = RobotClock()
        self._events: list[LinkEvent] = []
        self._hook: Callable[[], None] | None = None

    @property
    def name(self) -> str:
        where = ",".join(self._settings.zenoh_endpoints) or self._listen()
        return f"zenoh://{where}/{keys.feedback_key(self._settings.cell, self._settings.arm)}"

    def _listen(self) -> str:
        return f"tcp/{self._settings.host}:{self._settings.port}"

    async def open(self) -> None:
        if self._session is not None:
            return
        self._loop = asyncio.get_running_loop()
        endpoints = self._settings.zenoh_endpoints
        settings = SessionSettings(
            mode="peer",
            connect=endpoints,
            listen=() if endpoints else (self._listen(),),
            config_path=self._settings.zenoh_config_path,
        )
        session = await asyncio.to_thread(open_session, settings)
        cell, arm = self._settings.cell, self._settings.arm
        self._publisher = session.declare_publisher(
            keys.target_key(cell, arm),
            encoding=_MSGPACK,
            congestion_control=zenoh.CongestionControl.DROP,
            express=True,
        )
        self._subscriber = session.declare_subscriber(keys.feedback_key(cell, arm), self._on_sample)
        self._session = session

    async def close(self) -> None:
        session, self._session = self._session, None
        if session is None:
            return
        for entity in (self._subscriber, self._publisher):
            if entity is not None:
                undeclare(entity)
        self._subscriber = self._publisher = None
        await asyncio.to_thread(close_session, session)
        self._fresh.set()  # wake a waiter: it sees the link closed

    # zenoh thread: decode, then hand over; never touch link state here.
    def _on_sample(self, sample: zenoh.Sample) -> None:
        loop = self._loop
        if loop is None:
            return
        try:
            item: RobotFeedback | str = decode_feedback(sample.payload.to_bytes())
        except LinkDecodeError as exc:
            item = exc.reason
        with contextlib.suppress(RuntimeError):  # loop closed while the session winds down
            loop.call_soon_threadsafe(self._accept, item)

    # loop thread
    def _accept(self, item: RobotFeedback | str) -> None:
        if isinstance(item, str):
            self._drops[item] += 1
            return
        if self._last_seqno is not None and item.seqno != 0 and item.seqno <= self._last_seqno:
            self._drops["stale"] += 1
            return
        now = self._loop.time() if self._loop is not None else 0.0
        if self._last_seqno is None or (item.seqno == 0 and self._last_seqno != 0):
            self._epoch += 1
            self._events.append(LinkEvent("session_started", f"robot seqno {item.seqno}", now))
        self._last_seqno = item.seqno
        self._latest = item
        self.arrival = now
        self._fresh.set()
        if self._hook is not None:
            self._hook()

    async def next_state(self, timeout: float | None) -> RobotState | None:
        feedback = await self._next_feedback(timeout)
        return None if feedback is None else self._state(feedback)

    def take_state(self) -> RobotState | None:
        feedback = self._take_latest()
        return None if feedback is None else self._state(feedback)

    def on_arrival(self, hook: Callable[[], None] | None) -> None:
        self._hook = hook

    def _state(self, feedback: RobotFeedback) -> RobotState:
        t = self._clock.seconds(feedback.time_ms, self._epoch)
        return state_from_feedback(feedback, t, self._epoch)

    def take_events(self) -> list[LinkEvent]:
        events, self._events = self._events, []
        return events

    async def _next_feedback(self, timeout: float | None) -> RobotFeedback | None:
        if self._session is None:
            raise RuntimeError(f"{self.name}: link not open")
        if self._latest is self._returned:
            self._fresh.clear()
            # A stalled loop can time out with the feedback already here: it is looked at below.
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._fresh.wait(), timeout)
            if self._session is None:
                return None
        return self._take_latest()

    def _take_latest(self) -> RobotFeedback | None:
        """The newest feedback, if not returned yet (it is now), else None."""
        if self._latest is self._returned:
            return None
        self._returned = self._latest
        return self._latest

    def send(self, target: ArmTarget) -> bool:
        if self._settings.command_mode == "pose":
            return self._send(
                Target(
                    seqno=self._seqno,
                    position=target.position,
                    quaternion=target.quaternion,
                    cartesian_speeds=target.cartesian_speeds,
                )
            )
        return self._send(
            Target(seqno=self._seqno, joints=target.joints, joint_speeds=target.joint_speeds)
        )

    def _send(self, target: Target) -> bool:
        """Raises ValueError for a malformed target (as the EGM link does)."""
        if self._publisher is None or self._latest is None:
            return False
        payload = encode_target(target)
        try:
            self._publisher.put(payload)
        except zenoh.ZError:
            self._drops["send_error"] += 1
            return False
        self._seqno += 1
        return True

    def drops(self) -> dict[str, int]:
        return dict(self._drops)

    def arrival_time(self) -> float | None:
        return self.arrival


register_link("zenoh", ZenohLink)
