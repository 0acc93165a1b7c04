"""Sans-I/O EGM sessions (aioquic style): bytes and time in, events and bytes out.

:class:`SensorSession` is the service side (the UDP server): it validates the robot's
datagrams, follows the robot's ``seqno`` and builds commands with its own ``seqno``/``tm``.
:class:`RobotSession` is the robot side (used by the simulator and tests): it builds feedback
and keeps the newest valid sensor command.

Neither touches a socket or a clock: ``now`` (seconds, monotonic) is passed in. Nothing in
``receive_datagram`` raises into the caller; every dropped datagram is returned as an event,
counted in ``drops`` (a :class:`collections.Counter` keyed by reason) and logged on
``logging.getLogger("forceplan.egm")`` (first occurrence of a reason and then at most once per
``log_interval`` seconds at WARNING, the rest at DEBUG).

Robot sequence tracking (:class:`SensorSession`), with ``d = (seqno - newest) mod 2**32``:

- no session yet, or the session's peer silent for more than ``session_timeout`` and a valid
  datagram from a new address -> :class:`SessionStarted` (``reason`` "first" / "new_peer");
- ``d == 0`` -> :class:`Duplicate` (dropped);
- ``0 < d < 2**31`` -> accepted; ``d > 1`` also gives :class:`SequenceGap` (``missing = d-1``);
- backwards: ``seqno == 0`` or more than ``reorder_window`` back -> a new robot session
  (:class:`SessionStarted`, reason "restart"); otherwise :class:`Reordered` (dropped: the newest
  wins);
- accepted by seqno, but the robot's ``tm`` more than ``stale_tm_ms`` behind the newest ``tm``,
  or (with ``max_age`` set) older than ``max_age`` by the latency estimate below ->
  :class:`Stale` (dropped);
- another address while the session is up -> :class:`Dropped` ("foreign_peer"), not decoded;
- an address that ``admit_address`` refuses -> :class:`Dropped` ("foreign_address"), not decoded;
- undecodable -> :class:`Dropped` with the :class:`~adapters.egm.codec.EgmDecodeError` reason.

Who may become the robot: a session ("first", "new_peer", "restart") opens only after
``admit_after`` consecutive plausible feedbacks from one address: seqno +1 each, ``tm`` going
forward by at most ``max_tm_step_ms`` and, with ``require_ready``, motors on and the MCI
running. Until then each datagram
is dropped as "admitting" (or "implausible" when it fails a check), so a stranger's datagram
never opens a session, never receives a reply and never moves the arm. Each would-be robot is
counted on its own (up to :data:`MAX_CANDIDATES` addresses), so a stranger's datagrams in
between cannot hold the real robot's admission back.

Age estimate for ``max_age``: ``offset = now_ms - tm`` is tracked as a running minimum (the
fastest delivery seen, allowed to creep up by ``drift_allowance`` ms per ms to follow clock
drift); a datagram's age is ``offset - min_offset``.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, TypedDict, Unpack

import numpy as np
import numpy.typing as npt

from forceplan.adapters.egm.codec import (
    EgmDecodeError,
    SensorEncoder,
    decode_robot,
    decode_sensor,
    encode_robot,
)
from forceplan.adapters.egm.messages import (
    FloatArray,
    MciState,
    MotorState,
    RapidState,
    RobotFeedback,
    SensorCommand,
)

__all__ = [
    "Address",
    "CommandReceived",
    "Dropped",
    "Duplicate",
    "EgmEvent",
    "FeedbackReceived",
    "Reordered",
    "RobotSession",
    "SensorSession",
    "SequenceGap",
    "SessionLost",
    "SessionStarted",
    "Stale",
    "Targets",
]

logger = logging.getLogger("forceplan.egm")

Address = tuple[Any, ...]
"""A socket address as asyncio gives it: ``(host, port)`` or the IPv6 4-tuple."""


class Targets(TypedDict, total=False):
    """What a sensor command may carry (SI units); a target left out or None is not sent."""

    joints: npt.ArrayLike | None
    joint_speeds: npt.ArrayLike | None
    position: npt.ArrayLike | None
    quaternion: npt.ArrayLike | None
    cartesian_speeds: npt.ArrayLike | None
    rapid_dnum: npt.ArrayLike | None
    rapid_digital: bool | None


_U32: Final = 2**32
_HALF: Final = 2**31
MAX_CANDIDATES: Final = 64
"""Would-be robots tracked at once during admission (least recently heard dropped first)."""


# --------------------------------------------------------------------------- events


@dataclass(frozen=True, slots=True)
class SessionStarted:
    """A new peer session began. ``seqno``: the peer's first seqno; ``reason``: "first",
    "new_peer" (old peer silent > session_timeout), "restart" (seqno back to 0 or a big
    backward jump)."""

    addr: Address
    now: float
    seqno: int
    reason: str


@dataclass(frozen=True, slots=True)
class FeedbackReceived:
    """A valid, in-order robot feedback (SI), its source and arrival time."""

    feedback: RobotFeedback
    addr: Address
    now: float


@dataclass(frozen=True, slots=True)
class CommandReceived:
    """A valid, newest sensor command (SI), its source and arrival time (robot side)."""

    command: SensorCommand
    addr: Address
    now: float


@dataclass(frozen=True, slots=True)
class Dropped:
    """A datagram dropped before sequencing: decode error reason or "foreign_peer"."""

    reason: str
    detail: str
    addr: Address | None = None


@dataclass(frozen=True, slots=True)
class SequenceGap:
    """``missing`` peer datagrams were skipped between ``expected`` and ``got`` (accepted)."""

    missing: int
    expected: int
    got: int


@dataclass(frozen=True, slots=True)
class Duplicate:
    """Same seqno as the newest accepted (dropped)."""

    seqno: int


@dataclass(frozen=True, slots=True)
class Reordered:
    """Older than the newest accepted ``newest`` (dropped: newest wins)."""

    seqno: int
    newest: int


@dataclass(frozen=True, slots=True)
class Stale:
    """In order by seqno but too old (``age_ms`` behind, by tm or by the age estimate)."""

    seqno: int
    age_ms: float


@dataclass(frozen=True, slots=True)
class SessionLost:
    """The peer has been silent for ``silent_for`` s (> session_timeout); from handle_timer."""

    addr: Address
    silent_for: float


EgmEvent = (
    SessionStarted
    | FeedbackReceived
    | CommandReceived
    | Dropped
    | SequenceGap
    | Duplicate
    | Reordered
    | Stale
    | SessionLost
)


# --------------------------------------------------------------------------- helpers


class _DropLog:
    """Count drops and log them with per-reason rate limiting (virtual time)."""

    def __init__(self, name: str, interval: float) -> None:
        self.counts: Counter[str] = Counter()
        self._name = name
        self._interval = interval
        self._last: dict[str, float] = {}
        self._since: Counter[str] = Counter()

    def drop(self, reason: str, detail: str, now: float) -> None:
        self.counts[reason] += 1
        self._since[reason] += 1
        last = self._last.get(reason)
        if last is None or now - last >= self._interval:
            logger.warning(
                "%s: dropped %d datagram(s) (%s): %s",
                self._name,
                self._since[reason],
                reason,
                detail,
            )
            self._last[reason] = now
            self._since[reason] = 0
        else:
            logger.debug("%s: dropped (%s): %s", self._name, reason, detail)


def _implausible(fb: RobotFeedback) -> str | None:
    """Why `fb` cannot come from a robot ready for EGM motion, or None."""
    if fb.motor_state is not MotorState.ON:
        return f"motors {fb.motor_state.name.lower()}"
    if fb.mci_state is not MciState.RUNNING:
        return f"MCI {fb.mci_state.name.lower()}"
    return None


def _ms_since(start: float, now: float) -> int:
    return max(0, round((now - start) * 1000.0)) % _U32


# --------------------------------------------------------------------------- sensor side


class SensorSession:
    """Service side of one EGM channel (one robot motion task).

    Args:
        session_timeout: seconds of silence after which the peer is considered gone (another
            address may then start a session; ``handle_timer`` reports :class:`SessionLost`).
        reorder_window: how far back (in seqno) a datagram is seen as reordered rather than
            as a robot restart.
        stale_tm_ms: drop a datagram whose robot ``tm`` is this far behind the newest ``tm``.
        max_age: if set, drop datagrams estimated older than this many seconds.
        drift_allowance: creep rate of the minimum-latency estimate (ms per ms).
        log_interval: minimum seconds between WARNING logs per drop reason.
        admit_address: which source addresses may be the robot (None: any).
        admit_after: consecutive plausible feedbacks before a session opens (1: the first).
        require_ready: a plausible feedback also reports motors on and the MCI running.
        max_tm_step_ms: the largest forward step of ``tm`` between admission feedbacks.
        decode: the robot datagram decoder: :func:`~adapters.egm.codec.decode_robot`, or
            :func:`~adapters.egm.codec.decode_robot_state` (same checks, cheaper, only the
            fields a sensor acts on) for a service that needs no more.
    """

    def __init__(
        self,
        *,
        admit_address: Callable[[Address], bool] | None = None,
        admit_after: int = 1,
        require_ready: bool = False,
        max_tm_step_ms: int = 100,
        session_timeout: float = 0.5,
        reorder_window: int = 64,
        stale_tm_ms: int = 1000,
        max_age: float | None = None,
        drift_allowance: float = 1e-3,
        log_interval: float = 5.0,
        decode: Callable[[bytes], RobotFeedback] = decode_robot,
    ) -> None:
        self.session_timeout = session_timeout
        self._decode = decode
        self._encoder = SensorEncoder()  # one reused message for every command
        self.reorder_window = reorder_window
        self.stale_tm_ms = stale_tm_ms
        self.max_age = max_age
        self.drift_allowance = drift_allowance
        self._log = _DropLog("egm sensor", log_interval)
        self.peer: Address | None = None
        """Address of the robot in the current session (replies go there)."""
        self.sessions = 0
        """Number of robot sessions started."""
        self.accepted = 0
        """Feedback datagrams accepted."""
        self.commands_built = 0
        self.latest_feedback: RobotFeedback | None = None
        self.last_feedback_at: float | None = None
        self._newest_seqno: int | None = None
        self._newest_tm: int | None = None
        self._min_offset: float | None = None
        self._offset_at: float = 0.0
        self._lost_reported = False
        self._cmd_seqno = 0
        self._cmd_start: float | None = None
        self.admit_address = admit_address
        self.admit_after = max(1, admit_after)
        self.require_ready = require_ready
        self.max_tm_step_ms = max_tm_step_ms
        self.gaps = 0
        """Robot datagrams missing in sequence gaps (accepted sessions only)."""
        # Would-be robots: address -> (plausible feedbacks in a row, last seqno, last tm). Kept
        # per address, so that a stranger's datagrams cannot reset the real robot's count.
        self._candidates: dict[Address, tuple[int, int, int | None]] = {}

    @property
    def drops(self) -> Counter[str]:
        """Dropped datagrams by reason."""
        return self._log.counts

    def is_active(self, now: float) -> bool:
        """True while a peer is known and has been heard within ``session_timeout``."""
        return (
            self.peer is not None
            and self.last_feedback_at is not None
            and now - self.last_feedback_at <= self.session_timeout
        )

    # -- input

    def receive_datagram(self, data: bytes, addr: Address, now: float) -> list[EgmEvent]:
        """Feed one datagram from ``addr`` received at ``now``; never raises."""
        try:
            return self._receive(data, addr, now)
        except Exception as exc:  # defensive: a bug here must not kill the I/O loop
            logger.exception("egm sensor: internal error on datagram from %s", addr)
            self._log.drop("internal_error", repr(exc), now)
            return [Dropped("internal_error", repr(exc), addr)]

    def _drop(self, reason: str, detail: str, addr: Address, now: float) -> list[EgmEvent]:
        self._log.drop(reason, f"{detail} from {addr}", now)
        return [Dropped(reason, detail, addr)]

    def _receive(self, data: bytes, addr: Address, now: float) -> list[EgmEvent]:
        if self.admit_address is not None and not self.admit_address(addr):
            return self._drop("foreign_address", "not the configured robot address", addr, now)
        new_peer = False
        if self.peer is not None and addr != self.peer:
            if self.is_active(now):
                return self._drop("foreign_peer", f"session is with {self.peer}", addr, now)
            new_peer = True
        try:
            fb = self._decode(data)
        except EgmDecodeError as exc:
            return self._drop(exc.reason, exc.detail, addr, now)

        events: list[EgmEvent] = []
        start_reason: str | None = None
        if self.peer is None or self._newest_seqno is None:
            start_reason = "first"
        elif new_peer:
            start_reason = "new_peer"
        else:
            d = (fb.seqno - self._newest_seqno) % _U32
            if d == 0:
                self._log.drop("duplicate", f"seqno {fb.seqno}", now)
                return [Duplicate(fb.seqno)]
            if d >= _HALF:
                back = _U32 - d
                if fb.seqno == 0 or back > self.reorder_window:
                    start_reason = "restart"
                else:
                    self._log.drop("reordered", f"seqno {fb.seqno} < {self._newest_seqno}", now)
                    return [Reordered(fb.seqno, self._newest_seqno)]
            else:
                stale = self._stale_age(fb, now)
                if stale is not None:
                    self._log.drop("stale", f"seqno {fb.seqno} {stale:.1f} ms old", now)
                    return [Stale(fb.seqno, stale)]
                if d > 1:
                    self.gaps += d - 1
                    events.append(SequenceGap(d - 1, (self._newest_seqno + 1) % _U32, fb.seqno))

        if start_reason is not None:
            refused = self._admission(fb, addr)
            if refused is not None:
                return self._drop(refused[0], refused[1], addr, now)
            events.append(self._open(addr, now, fb.seqno, start_reason))
        self._newest_seqno = fb.seqno
        if fb.time_ms is not None:
            self._newest_tm = fb.time_ms
            if self.max_age is not None:  # the latency estimate serves max_age alone
                self._track_offset(fb.time_ms, now)
        self.last_feedback_at = now
        self.latest_feedback = fb
        self._lost_reported = False
        self.accepted += 1
        events.append(FeedbackReceived(fb, addr, now))
        return events

    def _open(self, addr: Address, now: float, seqno: int, reason: str) -> SessionStarted:
        self.peer = addr
        self.sessions += 1
        self._min_offset = None
        self._newest_tm = None
        self._cmd_seqno = 0
        self._cmd_start = now
        logger.info("egm sensor: robot session %s from %s (seqno %d)", reason, addr, seqno)
        return SessionStarted(addr, now, seqno, reason)

    def _admission(self, fb: RobotFeedback, addr: Address) -> tuple[str, str] | None:
        """None when `fb` completes the admission of a new session from `addr`; otherwise
        the drop reason and detail."""
        previous = self._candidates.pop(addr, None)
        problem = _implausible(fb) if self.require_ready else None
        if problem is not None:
            return "implausible", problem
        count = 1
        if previous is not None:
            c_count, c_seqno, c_tm = previous
            step = None if fb.time_ms is None or c_tm is None else (fb.time_ms - c_tm) % _U32
            if fb.seqno == (c_seqno + 1) % _U32 and (
                step is None or 0 < step <= self.max_tm_step_ms
            ):
                count = c_count + 1
        if count < self.admit_after:
            if len(self._candidates) >= MAX_CANDIDATES:  # the least recently heard goes
                del self._candidates[next(iter(self._candidates))]
            self._candidates[addr] = (count, fb.seqno, fb.time_ms)
            return "admitting", f"{count} of {self.admit_after} plausible feedbacks"
        self._candidates.clear()
        return None

    def _stale_age(self, fb: RobotFeedback, now: float) -> float | None:
        if fb.time_ms is None:
            return None
        if self._newest_tm is not None:
            behind = (self._newest_tm - fb.time_ms) % _U32
            if behind < _HALF and behind > self.stale_tm_ms:
                return float(behind)
        if self.max_age is not None and self._min_offset is not None:
            offset = self._offset(fb.time_ms, now)
            age = offset - self._current_min_offset(now)
            if age > self.max_age * 1000.0:
                return age
        return None

    def _offset(self, tm: int, now: float) -> float:
        # now in ms minus the robot's tm, unwrapped around the first offset seen.
        raw = now * 1000.0 - tm
        if self._min_offset is not None:
            raw += round((self._min_offset - raw) / _U32) * _U32
        return raw

    def _current_min_offset(self, now: float) -> float:
        assert self._min_offset is not None
        return self._min_offset + self.drift_allowance * (now - self._offset_at) * 1000.0

    def _track_offset(self, tm: int, now: float) -> None:
        offset = self._offset(tm, now)
        if self._min_offset is None or offset < self._current_min_offset(now):
            self._min_offset = offset
        else:
            self._min_offset = self._current_min_offset(now)
        self._offset_at = now

    # -- timers

    def get_timer(self) -> float | None:
        """Absolute time at which :meth:`handle_timer` has something to say, or None."""
        if self.peer is None or self.last_feedback_at is None or self._lost_reported:
            return None
        return self.last_feedback_at + self.session_timeout

    def handle_timer(self, now: float) -> list[EgmEvent]:
        """Report :class:`SessionLost` once when the peer has gone silent."""
        t = self.get_timer()
        if t is None or now <= t or self.peer is None or self.last_feedback_at is None:
            return []
        self._lost_reported = True
        logger.warning(
            "egm sensor: robot %s silent for %.3f s", self.peer, now - self.last_feedback_at
        )
        return [SessionLost(self.peer, now - self.last_feedback_at)]

    # -- output

    def build_command(self, now: float, **targets: Unpack[Targets]) -> bytes:
        """Encode the next command (SI units) with this session's seqno and tm.

        ``seqno`` starts at 0 for every robot session and goes up by one per built command;
        ``tm`` is ms since the robot session started (mod 2**32).

        Raises:
            ValueError: bad targets (shape, NaN/inf, non-unit quaternion); seqno is not used up.
        """
        if self._cmd_start is None:
            self._cmd_start = now
        data = self._encoder.encode(self._cmd_seqno, _ms_since(self._cmd_start, now), **targets)
        self._cmd_seqno = (self._cmd_seqno + 1) % _U32
        self.commands_built += 1
        return data


def _arr(value: npt.ArrayLike | None) -> FloatArray | None:
    if value is None:
        return None
    return np.asarray(value, dtype=np.float64)


# --------------------------------------------------------------------------- robot side


class RobotSession:
    """Robot side of one EGM channel: builds ``EgmRobot`` feedback, keeps the newest command.

    Args:
        sensor_addr: if given, commands from any other address are dropped ("foreign_peer").
        reorder_window: how far back (in sensor seqno) a command counts as reordered; further
            back, or seqno 0, is a new sensor session and is accepted.
        log_interval: minimum seconds between WARNING logs per drop reason.

    The newest command wins: a command with the same seqno as the newest one replaces it (some
    clients never set seqno), an older one is dropped as :class:`Reordered`.
    """

    def __init__(
        self,
        *,
        sensor_addr: Address | None = None,
        reorder_window: int = 64,
        log_interval: float = 5.0,
    ) -> None:
        self.sensor_addr = sensor_addr
        self.reorder_window = reorder_window
        self._log = _DropLog("egm robot", log_interval)
        self.latest_command: SensorCommand | None = None
        self.last_command_at: float | None = None
        self.command_addr: Address | None = None
        self.accepted = 0
        self._seqno = 0
        self._start: float | None = None

    @property
    def drops(self) -> Counter[str]:
        """Dropped datagrams by reason."""
        return self._log.counts

    @property
    def seqno(self) -> int:
        """The seqno the next feedback will carry."""
        return self._seqno

    def restart(self) -> None:
        """Start a new robot session: seqno back to 0, tm from the next feedback, no command."""
        self._seqno = 0
        self._start = None
        self.latest_command = None
        self.last_command_at = None
        self.command_addr = None

    def build_feedback(
        self,
        now: float,
        *,
        joints: npt.ArrayLike,
        tcp_position: npt.ArrayLike | None,
        tcp_quaternion: npt.ArrayLike | None,
        planned_joints: npt.ArrayLike | None = None,
        planned_position: npt.ArrayLike | None = None,
        planned_quaternion: npt.ArrayLike | None = None,
        clock_s: float | None = None,
        motor_state: MotorState = MotorState.ON,
        mci_state: MciState = MciState.RUNNING,
        rapid_state: RapidState = RapidState.RUNNING,
        mci_convergence_met: bool | None = None,
        measured_force: npt.ArrayLike | None = None,
        fc_active: bool | None = None,
        utilization_rate: float | None = None,
        move_index: int | None = None,
        collision_triggered: bool | None = None,
        test_signals: npt.ArrayLike | None = None,
    ) -> bytes:
        """Encode the next feedback (SI units) with this session's seqno and tm.

        ``tm`` is ms since the first feedback of this robot session (mod 2**32).

        Raises:
            ValueError: bad values (shape, NaN/inf, non-unit quaternion); seqno is not used up.
        """
        if self._start is None:
            self._start = now
        joints_a = _arr(joints)
        assert joints_a is not None
        fb = RobotFeedback(
            seqno=self._seqno,
            time_ms=_ms_since(self._start, now),
            joints=joints_a,
            tcp_position=_arr(tcp_position),
            tcp_quaternion=_arr(tcp_quaternion),
            planned_joints=_arr(planned_joints),
            planned_position=_arr(planned_position),
            planned_quaternion=_arr(planned_quaternion),
            clock_s=clock_s,
            motor_state=motor_state,
            mci_state=mci_state,
            rapid_state=rapid_state,
            mci_convergence_met=mci_convergence_met,
            measured_force=_arr(measured_force),
            fc_active=fc_active,
            utilization_rate=utilization_rate,
            move_index=move_index,
            collision_triggered=collision_triggered,
            test_signals=_arr(test_signals),
        )
        data = encode_robot(fb)
        self._seqno = (self._seqno + 1) % _U32
        return data

    def receive_datagram(self, data: bytes, addr: Address, now: float) -> list[EgmEvent]:
        """Feed one datagram from the sensor; never raises."""
        try:
            return self._receive(data, addr, now)
        except Exception as exc:  # defensive: a bug here must not kill the I/O loop
            logger.exception("egm robot: internal error on datagram from %s", addr)
            self._log.drop("internal_error", repr(exc), now)
            return [Dropped("internal_error", repr(exc), addr)]

    def _receive(self, data: bytes, addr: Address, now: float) -> list[EgmEvent]:
        if self.sensor_addr is not None and addr != self.sensor_addr:
            self._log.drop("foreign_peer", f"from {addr}", now)
            return [Dropped("foreign_peer", f"expected {self.sensor_addr}", addr)]
        try:
            cmd = decode_sensor(data)
        except EgmDecodeError as exc:
            self._log.drop(exc.reason, f"{exc.detail} from {addr}", now)
            return [Dropped(exc.reason, exc.detail, addr)]
        events: list[EgmEvent] = []
        prev = self.latest_command
        if prev is None:
            events.append(SessionStarted(addr, now, cmd.seqno, "first"))
        else:
            d = (cmd.seqno - prev.seqno) % _U32
            if d >= _HALF:
                if cmd.seqno == 0 or _U32 - d > self.reorder_window:
                    events.append(SessionStarted(addr, now, cmd.seqno, "restart"))
                else:
                    self._log.drop("reordered", f"seqno {cmd.seqno} < {prev.seqno}", now)
                    return [Reordered(cmd.seqno, prev.seqno)]
            elif d > 1:
                events.append(SequenceGap(d - 1, (prev.seqno + 1) % _U32, cmd.seqno))
        self.latest_command = cmd
        self.last_command_at = now
        self.command_addr = addr
        self.accepted += 1
        events.append(CommandReceived(cmd, addr, now))
        return events
