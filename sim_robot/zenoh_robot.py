"""The robot side of the zenoh robot link (`--transport zenoh`): one peer session, per arm a
feedback publisher (`forceplan/<cell>/<arm>/robot/feedback`) and a target subscriber.

As with EGM, the robot speaks first every cycle and connects to the service's endpoint
(`tcp/<host>:<port>` of each arm's sensor `Endpoint`, or explicit `endpoints`). Targets arrive
on zenoh threads: the callback only appends to a bounded deque (oldest dropped: only the newest
target matters) and writes one byte to a self-pipe, so the runner's `select` wakes up.
"""

from __future__ import annotations

import collections
import contextlib
import os
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence

import zenoh

from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh._typed import close_session, undeclare
from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.adapters.zenoh.robot_codec import LinkDecodeError, decode_target, encode_feedback
from forceplan.sim_robot.arm import ArmFeedback
from forceplan.sim_robot.config import SimFile
from forceplan.sim_robot.motion import Command
from forceplan.sim_robot.transport import Endpoint, Received, feedback_fields

_QUEUE = 1024  # targets kept between polls, all arms together
_MSGPACK = zenoh.Encoding("application/msgpack")


class ZenohRobotTransport:
    def __init__(
        self,
        cfg: SimFile,
        sensors: list[Endpoint],
        *,
        endpoints: Sequence[str] = (),
        config_path: str | None = None,
    ) -> None:
        self.cell = cfg.cell.name
        self.names = [a.name for a in cfg.cell.arms]
        self.connect = list(endpoints) or [f"tcp/{s.host}:{s.port}" for s in sensors]
        self._drops: Counter[str] = Counter()
        self._seqno = [0] * len(self.names)
        # (arm, payload, monotonic arrival time)
        self._inbox: collections.deque[tuple[int, bytes, float]] = collections.deque(maxlen=_QUEUE)
        self._lock = threading.Lock()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        settings = SessionSettings(mode="peer", connect=self.connect, config_path=config_path)
        self._session: zenoh.Session | None = open_session(settings)
        self._publishers = [
            self._session.declare_publisher(
                keys.feedback_key(self.cell, name), encoding=_MSGPACK, express=True
            )
            for name in self.names
        ]
        self._subscribers = [
            self._session.declare_subscriber(keys.target_key(self.cell, name), self._callback(i))
            for i, name in enumerate(self.names)
        ]

    def _callback(self, arm: int) -> Callable[[zenoh.Sample], None]:
        def on_target(sample: zenoh.Sample) -> None:  # zenoh thread: queue and wake, no more
            with self._lock:
                if len(self._inbox) == self._inbox.maxlen:
                    self._drops["queue_full"] += 1
                self._inbox.append((arm, sample.payload.to_bytes(), time.monotonic()))
            with contextlib.suppress(BlockingIOError):  # pipe full: runner already woken
                os.write(self._wake_w, b"\0")

        return on_target

    def fileno_list(self) -> list[int]:
        return [self._wake_r]

    def send(self, arm: int, fb: ArmFeedback, now: float, utilization: float) -> float | None:
        feedback = RobotFeedback(
            seqno=self._seqno[arm],
            time_ms=round(now * 1000.0) & 0xFFFFFFFF,
            **feedback_fields(fb, utilization),
        )
        self._seqno[arm] = (self._seqno[arm] + 1) & 0xFFFFFFFF
        payload = encode_feedback(feedback)
        sent = time.monotonic()
        try:
            self._publishers[arm].put(payload)
        except zenoh.ZError:
            self._drops["send_error"] += 1
            return None
        return sent

    def poll(self, now: float) -> Received:
        with contextlib.suppress(BlockingIOError):
            while os.read(self._wake_r, 4096):
                pass
        with self._lock:
            items = list(self._inbox)
            self._inbox.clear()
        replied = [False] * len(self.names)
        commands: list[Command | None] = [None] * len(self.names)
        arrivals = [(arm, at) for arm, _, at in items]
        for arm, payload, _ in items:
            replied[arm] = True  # a bad payload is still an answer (as with EGM)
            try:
                commands[arm] = decode_target(payload)
            except LinkDecodeError as exc:
                self._drops[exc.reason] += 1
        return Received(replied, commands, arrivals)

    def restart(self, arm: int) -> None:
        self._seqno[arm] = 0

    def describe(self) -> list[str]:
        return [
            f"arm {name}: zenoh robot side {keys.feedback_key(self.cell, name)} -> "
            f"{', '.join(self.connect)}"
            for name in self.names
        ]

    @property
    def drops(self) -> Counter[str]:
        return Counter(self._drops)

    def close(self) -> None:
        session, self._session = self._session, None
        if session is None:
            return
        for entity in (*self._subscribers, *self._publishers):
            undeclare(entity)
        close_session(session)
        os.close(self._wake_r)
        os.close(self._wake_w)
