"""What a sensor-side program costs the robot: per arm, how soon after each feedback the first
reply arrives, and how many feedbacks got none before the next one was sent.

This is the robot's view, independent of whoever answers (our daemon, an echo client, any
EGM program): a reply is the first datagram on the arm's channel that arrived after the
feedback was sent and before the next feedback was sent. EGM replies carry no reference to the
feedback they answer, so this is the only attribution a robot can make too. Arrival times are
the kernel's receive timestamps where the transport has them (so the sim's own wake-up does
not count), else the time the sim read the datagram.

Memory is bounded: latencies go into a fixed log-linear histogram (exact to 1 µs below
256 µs, within 0.4 % above), whatever the run's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["LatencyHistogram", "ReplyStats"]

_SUB_BITS: Final = 8  # 256 sub-buckets per power of two above the exact range
_EXACT: Final = 1 << _SUB_BITS  # values below this many µs have a bucket each
_BUCKETS: Final = _EXACT + 40 * (_EXACT // 2)  # up to 2^48 µs, far beyond any run
OWN_MISSES_LISTED: Final = 1000  # robot times of the sensor's own misses kept, per arm


class LatencyHistogram:
    """Counts of latencies in integer microseconds, log-linear buckets (HDR-histogram style),
    preallocated; ``add`` never allocates."""

    def __init__(self) -> None:
        self.counts: NDArray[np.int64] = np.zeros(_BUCKETS, dtype=np.int64)
        self.total = 0
        self.sum_us = 0.0  # exact, for the mean: in lockstep, mean × count is the wall it cost
        self.max_us = 0.0

    @staticmethod
    def bucket(us: int) -> int:
        """The bucket of a latency of ``us`` µs (>= 0)."""
        if us < _EXACT:
            return us
        shift = us.bit_length() - _SUB_BITS
        index = _EXACT + (shift - 1) * (_EXACT // 2) + ((us >> shift) - _EXACT // 2)
        return min(index, _BUCKETS - 1)

    @staticmethod
    def bucket_value(index: int) -> float:
        """The middle of a bucket, in µs (the value itself in the exact range)."""
        if index < _EXACT:
            return float(index)
        shift, sub = divmod(index - _EXACT, _EXACT // 2)
        shift += 1
        low = (sub + _EXACT // 2) << shift
        return low + ((1 << shift) - 1) / 2.0

    def add(self, seconds: float) -> None:
        us = seconds * 1e6
        if not us >= 0.0:  # negative (clock step) or NaN: count as 0
            us = 0.0
        self.counts[self.bucket(int(us))] += 1
        self.total += 1
        self.sum_us += us
        self.max_us = max(self.max_us, us)

    def mean(self) -> float:
        """The mean latency, µs (exact, not bucketed); NaN when empty."""
        return self.sum_us / self.total if self.total else math.nan

    def percentile(self, p: float) -> float:
        """The p-th percentile (0-100), µs; NaN when empty. Never above the maximum."""
        if self.total == 0:
            return math.nan
        rank = max(1, math.ceil(p / 100.0 * self.total))
        index = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(self.bucket_value(index), self.max_us)


@dataclass
class _Arm:
    cycles: int = 0
    replies: int = 0
    missed: int = 0
    sent: float = math.nan  # time the newest feedback was sent
    handed_over: float = math.nan  # time its send returned: later if the sim was preempted
    answered: bool = True  # the newest feedback got its reply
    prev_sent: float = math.nan  # the one before: still open for replies sent before `sent`
    prev_answered: bool = True
    prev_short: bool = False  # the next feedback followed it within half a cycle
    missed_short: int = 0
    heard: bool = False  # a reply has arrived, ever
    early: bool = True  # the newest feedback was sent before any reply had arrived
    prev_early: bool = True
    missed_early: int = 0
    t: float = math.nan  # robot time of the newest feedback (s)
    prev_t: float = math.nan
    own_missed_at: list[float] = field(default_factory=list)
    own_missed_sent: list[float] = field(default_factory=list)  # their send times (monotonic)
    latency: LatencyHistogram = field(default_factory=LatencyHistogram)

    def count_miss(self) -> None:
        """The previous feedback got no reply: count it, and why when the sensor is excused."""
        self.missed += 1
        self.missed_short += self.prev_short
        self.missed_early += self.prev_early
        own = not (self.prev_short or self.prev_early)
        if own and len(self.own_missed_at) < OWN_MISSES_LISTED:
            self.own_missed_at.append(self.prev_t)
            self.own_missed_sent.append(self.prev_sent)


class ReplyStats:
    """Per-arm reply bookkeeping, driven with monotonic times (s) by the sim's runner."""

    def __init__(self, arms: list[str], cycle_s: float = 0.0) -> None:
        self.names = list(arms)
        self._arms = [_Arm() for _ in arms]
        self._short_s = cycle_s / 2.0

    def sent(
        self, arm: int, now: float, robot_t: float = math.nan, handed_over: float | None = None
    ) -> None:
        """Arm ``arm``'s feedback (of robot time ``robot_t``, s) left at ``now``, and its send
        returned at ``handed_over`` (default ``now``). The one before it is settled: answered,
        or missed if nothing arrived before this send. The gap before this send is counted from
        the previous send's return: a sim preempted while it sent gave the sensor that much
        less of the cycle, and the miss is the sim's."""
        a = self._arms[arm]
        if not a.prev_answered:
            a.count_miss()
        short = now - a.handed_over < self._short_s  # False for the first (NaN)
        a.prev_sent, a.prev_answered, a.prev_short = a.sent, a.answered, short
        a.prev_early, a.prev_t = a.early, a.t
        a.sent, a.answered, a.early, a.t = now, False, not a.heard, robot_t
        a.handed_over = now if handed_over is None else handed_over
        a.cycles += 1

    def arrived(self, arm: int, at: float) -> None:
        """A datagram for arm ``arm`` arrived at ``at`` (possibly read later)."""
        a = self._arms[arm]
        a.heard = True
        if at >= a.sent:
            if not a.answered:
                a.answered = True
                a.replies += 1
                a.latency.add(at - a.sent)
        elif at >= a.prev_sent and not a.prev_answered:
            # arrived before the newest send, read after it: the previous feedback's reply
            a.prev_answered = True
            a.replies += 1
            a.latency.add(at - a.prev_sent)

    def summary(self) -> dict[str, Any]:
        """``{"arms": {name: {"cycles", "replies", "missed_replies", "missed_after_short_gap",
        "missed_before_first_reply", "own_missed_at_s", "own_missed_sent_s",
        "reply_latency_us": {"p50", "p99", "p999", "max", "mean"}}}}``.
        ``cycles`` counts the feedbacks whose fate is known: a last one still unanswered when
        the run ended is not counted.

        ``missed_after_short_gap``: of the missed, those whose next feedback the sim sent
        within half a cycle of this one's send returning (it was late itself, sending or
        stepping, and caught up): a sensor that answers only the
        newest feedback, as EGM's rule has it, cannot answer the first of two that arrive
        together. ``missed_before_first_reply``: of the missed, those sent before anything had
        come back on the arm's channel: a sensor that admits a robot only after a few
        plausible feedbacks (the daemon: 3) leaves the first of them unanswered.
        ``own_missed_at_s``: the robot times (s) of the other misses, the sensor's own (the
        first ``OWN_MISSES_LISTED``), to find them in the sensor's own records;
        ``own_missed_sent_s``: the times they were sent (s, CLOCK_MONOTONIC, the clock of every
        process on this machine), to tell a late arrival at the sensor from a late reply."""
        out: dict[str, Any] = {}
        for name, arm in zip(self.names, self._arms, strict=True):
            # The previous feedback, still unanswered, is settled as the next send would.
            own_at, own_sent = list(arm.own_missed_at), list(arm.own_missed_sent)
            a = replace(arm, own_missed_at=own_at, own_missed_sent=own_sent)
            if not a.prev_answered:
                a.count_miss()
            cycles = a.cycles - (0 if a.answered else 1)
            h = a.latency

            def us(value: float) -> float | None:
                return None if math.isnan(value) else round(value, 1)

            out[name] = {
                "cycles": cycles,
                "replies": a.replies,
                "missed_replies": a.missed,
                "missed_after_short_gap": a.missed_short,
                "missed_before_first_reply": a.missed_early,
                "own_missed_at_s": [
                    None if math.isnan(t) else round(t, 4) for t in a.own_missed_at
                ],
                "own_missed_sent_s": [round(t, 6) for t in a.own_missed_sent],
                "reply_latency_us": {
                    "p50": us(h.percentile(50.0)),
                    "p99": us(h.percentile(99.0)),
                    "p999": us(h.percentile(99.9)),
                    "max": us(h.max_us) if h.total else None,
                    "mean": us(h.mean()),
                },
            }
        return {"arms": out}
