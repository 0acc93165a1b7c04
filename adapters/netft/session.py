"""Sans-I/O Net F/T client session: datagrams and time in, requests and samples out.

:class:`NetFtSession` never touches a socket or a clock; ``now`` (seconds, one monotonic
clock) is passed in. It is fed every datagram the box sends (:meth:`receive_datagram`), says
when to send the start request again after a silence (:meth:`poll`, :meth:`get_timer`) and
gives the newest sample with the mean of the samples since the previous call (:meth:`take`).

Sequence tracking, per record, with ``d = (rdt_sequence - newest) mod 2**32``:

- ``d == 0``: a duplicate (dropped, ``drops["duplicate"]``);
- ``0 < d < 2**31``: accepted; ``d - 1`` records were lost (``stats["rdt_lost"]``);
- backwards by at most ``reorder_window``: reordered (dropped, ``drops["reordered"]``: the
  newest wins); further back, or ``rdt_sequence == 1``, or any step back after a start request
  sent since the newest record: a new stream (the box restarts its count at each start
  request; ``stats["stream_restarts"]``).

The box's own sample counter ``ft_sequence`` is tracked apart: gaps are samples the box took
but did not send (``stats["ft_skipped"]``), a value repeated over ``frozen_records``
consecutive records means the box's sampling is stuck (problem "frozen"), a backward jump
(``stats["ft_backward"]``) a reboot. It is also the box's clock: sample ``k`` was taken at
``k / sample_rate_hz`` box seconds, so ``now - k / rate`` is constant while delivery is timely;
its running minimum (allowed to creep up by ``drift`` s/s) is the fastest delivery seen, and
the excess over it, at the first take that sees a record, is that record's lateness (problem
"delayed"). A repeat (stuck sampling) or a reboot breaks that relation: the minimum starts
again after one. A stream that stops is not late but stale: its newest record keeps the
lateness it came with, and its age grows.

Two clocks: ``now`` stamps the datagrams (the host's). Given ``ref_time`` (the robot's time),
:meth:`take` judges the sample on that clock: the lateness against the box's clock, and the
age since the first take that saw the newest record (so, to one take period). In lockstep the
box follows simulated time and the wall clock does not: a slowed sim must not look stale.

Malformed datagrams never raise: they are dropped and counted by the codec's reason.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from forceplan.adapters.netft.codec import (
    Calibration,
    Command,
    FloatArray,
    RdtDecodeError,
    RdtRecord,
    build_request,
    decode_records,
)

__all__ = ["NetFtSession", "SessionConfig", "WrenchSample"]

logger = logging.getLogger("forceplan.netft")

_U32: Final = 2**32
_HALF: Final = 2**31


@dataclass(frozen=True, slots=True)
class SessionConfig:
    """How the client reads one box. Times in s."""

    calibration: Calibration = field(default_factory=Calibration)
    start_command: Command = Command.START_REALTIME
    sample_count: int = 0  # 0: stream until stopped
    sample_rate_hz: float = 1000.0  # the box's ft_sequence rate; 0: no lateness estimate
    silence_s: float = 0.1  # no record this long (and no request): send the start again
    # The thresholds fit a daemon whose force watchdog allows 50 ms (safety.force_timeout):
    # it takes age + lateness as the sample's age, so a sample 50 ms late is as old as a
    # stale one. A stream is stale when it is silent that long; a timely box's records
    # arrive within 8 ms (4 ms cycles, 8 per datagram), so 30 ms late is "delayed" with the
    # budget to spare, and names the problem before the watchdog trips on the age.
    max_age_s: float = 0.05  # newest sample received longer ago: problem "stale"
    max_lateness_s: float = 0.03  # newest sample behind the box's clock by more: "delayed"
    frozen_records: int = 5  # ft_sequence unchanged over this many records: "frozen"
    status_mask: int = 0xFFFF_FFFF  # status bits that make a sample unhealthy
    reorder_window: int = 64  # records back at most that count as reordered (dropped)
    drift: float = 1e-4  # s/s: box and host clocks may drift this much apart

    def __post_init__(self) -> None:
        if not Command(self.start_command).starts_stream:
            raise ValueError(f"start_command must start a stream, got {self.start_command!r}")
        for name in ("silence_s", "max_age_s", "max_lateness_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"SessionConfig.{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz >= 0.0):
            raise ValueError(f"sample_rate_hz must be >= 0, got {self.sample_rate_hz!r}")
        if self.frozen_records < 1 or self.reorder_window < 0 or not 0 <= self.status_mask < _U32:
            raise ValueError("frozen_records >= 1, reorder_window >= 0, status_mask a uint32")


@dataclass(frozen=True, slots=True)
class WrenchSample:
    """The newest sample at a :meth:`NetFtSession.take`, SI (N, N·m), sensor frame.

    ``mean`` averages the ``count`` records accepted since the previous take (``count == 0``:
    nothing new, ``mean`` is the newest). ``age_s``: time since the newest record arrived
    (with ``ref_time``: on that clock, since the first take that saw it); ``lateness_s``: how
    far it was behind the box's clock when first taken (0 when not estimated).
    ``problem`` is None for a healthy sample, else a short reason ("stale: ...", "status
    0x...", "frozen: ...", "delayed: ..."). A sample is stale when its age, or its age with
    its lateness (how old what it measured is), is over ``max_age_s``.
    """

    wrench: FloatArray
    mean: FloatArray
    count: int
    rdt_sequence: int
    ft_sequence: int
    status: int
    received_at: float
    age_s: float
    lateness_s: float
    problem: str | None

    @property
    def healthy(self) -> bool:
        return self.problem is None


class NetFtSession:
    """One client of one box. Not thread-safe: feed it from one loop."""

    def __init__(self, config: SessionConfig | None = None) -> None:
        self.config = config or SessionConfig()
        self._scale = self.config.calibration.scale
        self.drops: Counter[str] = Counter()
        """Dropped datagrams/records by reason."""
        self.stats: Counter[str] = Counter()
        """records, datagrams, rdt_lost, ft_skipped, ft_repeats, ft_backward,
        stream_restarts, start_requests, bad_status."""
        self._wanted = False
        self._requested_at: float | None = None
        self._rdt: int | None = None
        self._ft: int | None = None
        self._ft_clock = 0  # ft_sequence unwrapped since the last reset
        self._repeats = 0
        self._newest: RdtRecord | None = None
        self._newest_w = np.zeros(6)
        self._newest_at = 0.0
        self._sum = np.zeros(6)
        self._n = 0
        self._floor: float | None = None  # fastest delivery seen: min of now - box time
        self._floor_at = 0.0
        self._late = 0.0  # the newest record's lateness, at the first take that saw it
        self._seen_ref = 0.0  # ref_time of that take

    # ------------------------------------------------------------------------ requests
    def start(self, now: float) -> bytes:
        """The start request, to send now; the session then keeps the stream going."""
        self._wanted = True
        return self._start_request(now)

    def stop(self) -> bytes:
        """The stop request; no more restarts."""
        self._wanted = False
        return build_request(Command.STOP)

    @staticmethod
    def bias_request() -> bytes:
        """The box's software bias (tare in the box: later samples read relative to now)."""
        return build_request(Command.SET_BIAS)

    @staticmethod
    def reset_latch_request() -> bytes:
        return build_request(Command.RESET_LATCH)

    def _start_request(self, now: float) -> bytes:
        self._requested_at = now
        self.stats["start_requests"] += 1
        cfg = self.config
        return build_request(cfg.start_command, cfg.sample_count)

    def get_timer(self) -> float | None:
        """When :meth:`poll` may next have a request to send (None: nothing planned)."""
        if not self._wanted:
            return None
        if self._requested_at is None:
            return -math.inf
        last = self._requested_at
        if self._newest is not None:
            last = max(last, self._newest_at)
        return last + self.config.silence_s

    def poll(self, now: float) -> bytes | None:
        """The start request again if the stream has been silent for ``silence_s``."""
        when = self.get_timer()
        if when is None or now < when:
            return None
        if self._requested_at is not None:
            silent = now - when + self.config.silence_s
            logger.info("netft: no record for %.3f s, sending the start again", silent)
        return self._start_request(now)

    # ------------------------------------------------------------------------ datagrams
    def receive_datagram(self, data: bytes, now: float) -> int:
        """Feed one datagram received at ``now``; returns the records accepted."""
        self.stats["datagrams"] += 1
        try:
            records = decode_records(data)
        except RdtDecodeError as exc:
            self._drop(exc.reason, exc.detail)
            return 0
        return sum(self._record(r, now) for r in records)

    def _drop(self, reason: str, detail: str) -> None:
        first = reason not in self.drops
        self.drops[reason] += 1
        (logger.warning if first else logger.debug)("netft: dropped (%s): %s", reason, detail)

    def _record(self, r: RdtRecord, now: float) -> bool:
        if self._rdt is not None:
            d = (r.rdt_sequence - self._rdt) % _U32
            if d == 0:
                self._drop("duplicate", f"rdt_sequence {r.rdt_sequence}")
                return False
            if d >= _HALF:
                back = _U32 - d
                asked = self._requested_at is not None and self._requested_at > self._newest_at
                if back <= self.config.reorder_window and r.rdt_sequence != 1 and not asked:
                    self._drop("reordered", f"rdt_sequence {r.rdt_sequence} < {self._rdt}")
                    return False
                self.stats["stream_restarts"] += 1
            elif d > 1:
                self.stats["rdt_lost"] += d - 1
        self._rdt = r.rdt_sequence
        self._track_ft(r.ft_sequence)
        w = np.array(r.counts, dtype=np.float64) * self._scale
        self._newest, self._newest_w, self._newest_at = r, w, now
        self._sum += w
        self._n += 1
        self.stats["records"] += 1
        if r.status & self.config.status_mask:
            self.stats["bad_status"] += 1
        return True

    def _track_ft(self, ft: int) -> None:
        if self._ft is not None:
            d = (ft - self._ft) % _U32
            if d == 0:
                self._repeats += 1
                self.stats["ft_repeats"] += 1
            elif d < _HALF:
                if self._repeats:  # sampling was stuck: the box's clock lost that time
                    self._floor = None
                self._repeats = 0
                self._ft_clock += d
                if d > 1:
                    self.stats["ft_skipped"] += d - 1
            else:  # the box rebooted: its clock starts again
                self._repeats = 0
                self._ft_clock = 0
                self._floor = None
                self.stats["ft_backward"] += 1
        self._ft = ft

    # ------------------------------------------------------------------------ samples
    def take(self, now: float, ref_time: float | None = None) -> WrenchSample | None:
        """The newest sample and the mean since the last take (None before any record).

        ``now`` is on the clock the datagrams were stamped with. ``ref_time`` (default
        ``now``) is the clock the box's sample clock is compared with for the lateness: pass
        the robot's time when the box follows it (the sim in lockstep).
        """
        r = self._newest
        if r is None:
            return None
        count = self._n
        mean = self._sum / count if count else self._newest_w.copy()
        self._sum = np.zeros(6)
        self._n = 0
        ref = now if ref_time is None else ref_time
        if count:  # a new newest record: its lateness now, its age from now on the ref clock
            self._late = self._lateness(ref)
            self._seen_ref = ref
        age = now - self._newest_at if ref_time is None else max(0.0, ref - self._seen_ref)
        lateness = self._late
        return WrenchSample(
            wrench=self._newest_w.copy(),
            mean=mean,
            count=count,
            rdt_sequence=r.rdt_sequence,
            ft_sequence=r.ft_sequence,
            status=r.status,
            received_at=self._newest_at,
            age_s=age,
            lateness_s=lateness,
            problem=self._problem(r, age, lateness),
        )

    def _lateness(self, ref: float) -> float:
        rate = self.config.sample_rate_hz
        if rate <= 0.0:
            return 0.0
        offset = ref - self._ft_clock / rate
        if self._floor is None:
            self._floor = offset
        else:
            creep = self._floor + self.config.drift * max(0.0, ref - self._floor_at)
            self._floor = min(offset, creep)
        self._floor_at = ref
        return offset - self._floor

    def _problem(self, r: RdtRecord, age: float, lateness: float) -> str | None:
        cfg = self.config
        if age > cfg.max_age_s:
            return f"stale: newest sample {age * 1e3:.1f} ms old"
        if r.status & cfg.status_mask:
            return f"status 0x{r.status:08x}"
        if self._repeats >= cfg.frozen_records:
            return f"frozen: ft_sequence {r.ft_sequence} repeated {self._repeats} records"
        if lateness > cfg.max_lateness_s:
            return f"delayed: samples {lateness * 1e3:.1f} ms late"
        if age + lateness > cfg.max_age_s:  # fresh by its arrival, old by what it measured
            old, late = (age + lateness) * 1e3, lateness * 1e3
            return f"stale: newest sample {old:.1f} ms old ({late:.1f} ms late)"
        return None
