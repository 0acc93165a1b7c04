"""The kernel's realtime stamps onto the monotonic clock, with a preemption between the reads."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from forceplan.adapters import clocks

REALTIME_AHEAD_NS = 1_797_000_000_123_456_789  # CLOCK_REALTIME − CLOCK_MONOTONIC on the fake


class _ScriptedClocks:
    """Both clocks run from one true time that each read advances by 60 ns; `away_after`
    (read number: time away in ns) is a preemption after that read."""

    def __init__(self, away_after: dict[int, int]) -> None:
        self.now_ns, self.reads, self.away_after = 5_000_000_000, 0, away_after

    def _read(self) -> int:
        self.reads += 1
        self.now_ns += 60 + self.away_after.get(self.reads - 1, 0)
        return self.now_ns

    def monotonic_ns(self) -> int:
        return self._read()

    def time_ns(self) -> int:
        return self._read() + REALTIME_AHEAD_NS


def _use(monkeypatch: pytest.MonkeyPatch, fake: _ScriptedClocks) -> None:
    monkeypatch.setattr(
        clocks, "time", SimpleNamespace(monotonic_ns=fake.monotonic_ns, time_ns=fake.time_ns)
    )


@pytest.mark.parametrize("away_ns", [0, 300_000, 8_000_000])
def test_a_preemption_between_the_reads_does_not_skew_the_offset(
    monkeypatch: pytest.MonkeyPatch, away_ns: int
) -> None:
    """8 ms away between the first monotonic read and the realtime read (4 ms measured on a
    loaded CI core) would put every stamp of that poll 8 ms early with two plain reads."""
    fake = _ScriptedClocks({1: away_ns})
    _use(monkeypatch, fake)
    offset = clocks.monotonic_minus_realtime_ns()
    assert abs(offset + REALTIME_AHEAD_NS) <= 100
    assert fake.reads == (3 if away_ns <= 20_000 else 6)  # a clean first try is kept


def test_the_tightest_try_wins_when_every_try_was_preempted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    away = {0: 5_000_000, 4: 200_000, 6: 900_000, 9: 3_000_000}  # one per try, 0.2 ms least
    _use(monkeypatch, _ScriptedClocks(away))
    offset = clocks.monotonic_minus_realtime_ns()
    assert abs(offset + REALTIME_AHEAD_NS) <= 200_000 // 2 + 100


def test_a_stamp_converts_to_the_monotonic_time_it_was_taken_at() -> None:
    real, mono = time.time_ns(), time.monotonic()
    sec, nsec = divmod(real, 1_000_000_000)
    assert clocks.realtime_to_monotonic(sec, nsec) == pytest.approx(mono, abs=0.05)
    offset = clocks.monotonic_minus_realtime_ns()
    assert clocks.realtime_to_monotonic(sec, nsec, offset) == pytest.approx(
        (real + offset) * 1e-9, abs=1e-9
    )
