"""The sans-I/O client session: sequences, health, restarts, means; virtual time."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from forceplan.adapters.netft import (
    Calibration,
    Command,
    NetFtSession,
    RdtRecord,
    SessionConfig,
    build_request,
    decode_request,
    encode_record,
    encode_records,
)


def rec(rdt: int, ft: int | None = None, fz: int = 0, status: int = 0) -> bytes:
    return encode_record(RdtRecord(rdt, rdt if ft is None else ft, status, (0, 0, fz, 0, 0, 0)))


def session(**kw: Any) -> NetFtSession:
    s = NetFtSession(SessionConfig(**kw))
    s.start(0.0)
    return s


def test_start_then_healthy_stream_and_mean_since_last_take() -> None:
    s = NetFtSession(SessionConfig(calibration=Calibration(1e3, 1e3)))
    assert decode_request(s.start(0.0)).command is Command.START_REALTIME
    assert s.take(0.0) is None
    for k in range(1, 5):
        s.receive_datagram(rec(k, fz=1000 * k), 0.001 * k)
    a = s.take(0.0045)
    assert a is not None and a.healthy
    assert a.wrench[2] == pytest.approx(4.0) and a.mean[2] == pytest.approx(2.5)
    assert a.count == 4 and a.ft_sequence == 4 and a.age_s == pytest.approx(0.0005)
    b = s.take(0.005)
    assert b is not None and b.count == 0 and b.mean[2] == pytest.approx(4.0)


def test_gaps_duplicates_reorder_and_restart() -> None:
    s = session()
    for k, t in ((1, 0.001), (2, 0.002), (5, 0.003), (5, 0.004), (4, 0.005), (9, 0.006)):
        s.receive_datagram(rec(k), t)
    assert s.stats["rdt_lost"] == 2 + 3
    assert s.drops["duplicate"] == 1 and s.drops["reordered"] == 1
    s.receive_datagram(rec(1, ft=10), 0.007)  # the box restarted the stream at 1
    s.receive_datagram(rec(2, ft=11), 0.008)
    assert s.stats["stream_restarts"] == 1
    smp = s.take(0.008)
    assert smp is not None and smp.rdt_sequence == 2 and smp.healthy


def test_big_backward_jump_is_a_new_stream_not_a_reorder() -> None:
    s = session(reorder_window=8)
    s.receive_datagram(rec(1000), 0.0)
    s.receive_datagram(rec(990, ft=1001), 0.001)
    assert s.stats["stream_restarts"] == 1 and not s.drops


def test_malformed_datagrams_are_counted_never_raised() -> None:
    s = session()
    for junk in (b"", b"\x01" * 35, b"\x00" * 37, b"\x00" * 36 * 2000):
        assert s.receive_datagram(junk, 0.0) == 0
    assert dict(s.drops) == {"empty": 1, "length": 2, "oversized": 1}
    assert s.take(0.0) is None


def test_buffered_datagram_counts_every_record() -> None:
    s = session(start_command=Command.START_BUFFERED)
    recs = [RdtRecord(k, k, 0, (0, 0, k, 0, 0, 0)) for k in range(1, 11)]
    assert s.receive_datagram(encode_records(recs), 0.01) == 10
    smp = s.take(0.01)
    assert smp is not None and smp.count == 10 and smp.ft_sequence == 10


def test_status_bit_frozen_and_stale_are_problems() -> None:
    s = session()
    s.receive_datagram(rec(1, status=0x00020000), 0.001)
    smp = s.take(0.001)
    assert smp is not None and smp.problem == "status 0x00020000" and not smp.healthy
    for k in range(2, 9):  # rdt advances, ft stuck at 2
        s.receive_datagram(rec(k, ft=2), 0.001 * k)
    smp = s.take(0.008)
    assert smp is not None and smp.problem is not None and smp.problem.startswith("frozen")
    assert s.stats["ft_repeats"] == 6
    smp = s.take(0.5)
    assert smp is not None and smp.problem is not None and smp.problem.startswith("stale")


def test_status_mask_ignores_bits_outside_it() -> None:
    s = session(status_mask=0x8000_0000)
    s.receive_datagram(rec(1, status=0x1), 0.0)
    smp = s.take(0.0)
    assert smp is not None and smp.healthy


def test_delay_is_seen_against_the_box_clock() -> None:
    s = session(sample_rate_hz=1000.0)
    t = 0.0
    for k in range(1, 201):  # timely: ft k arrives at k ms (+ jitter)
        t = 0.001 * k + 0.0003 * (k % 3)
        s.receive_datagram(rec(k), t)
        if k % 4 == 0:
            smp = s.take(t)
            assert smp is not None and smp.healthy, smp
    for k in range(201, 400):  # the same stream, now 50 ms late
        t = 0.001 * k + 0.050
        s.receive_datagram(rec(k), t)
    smp = s.take(t)
    assert smp is not None and smp.problem is not None and smp.problem.startswith("delayed")
    assert 0.045 < smp.lateness_s < 0.055


def test_ref_time_is_the_clock_for_lateness() -> None:
    s = session(sample_rate_hz=1000.0)
    for k in range(1, 50):  # datagrams in a burst (lockstep), robot time follows the box
        s.receive_datagram(rec(k), 0.0001 * k)
        smp = s.take(0.0001 * k, ref_time=0.001 * k)
        assert smp is not None and smp.lateness_s < 1e-9


def test_a_stopped_stream_is_stale_not_late() -> None:
    s = session(sample_rate_hz=1000.0, max_age_s=0.05, max_lateness_s=0.03)
    for k in range(1, 101):
        s.receive_datagram(rec(k), 0.001 * k)
        s.take(0.001 * k)
    problems = []
    for k in range(101, 200):  # nothing arrives any more
        smp = s.take(0.001 * k)
        assert smp is not None and smp.lateness_s < 1e-9  # as late as it came
        problems.append(smp.problem)
    assert problems[40] is None  # 41 ms without a record: not yet stale
    assert all(p is not None and p.startswith("stale") for p in problems[55:]), problems


def test_a_sample_old_by_its_lateness_is_stale_and_says_how_late() -> None:
    """Records 20 ms late (not yet "delayed" at 30 ms) whose stream then stops: 35 ms after
    the last arrived, what it measured is 55 ms old, past the 50 ms of a stale stream."""
    s = session(sample_rate_hz=1000.0, max_age_s=0.05, max_lateness_s=0.03)
    for k in range(1, 101):  # timely
        s.receive_datagram(rec(k), 0.001 * k)
        s.take(0.001 * k)
    for k in range(101, 121):  # 20 ms late from here on
        s.receive_datagram(rec(k), 0.001 * k + 0.020)
        smp = s.take(0.001 * k + 0.020)
        assert smp is not None and smp.healthy, smp
    last = 0.120 + 0.020
    early = s.take(last + 0.025)  # 45 ms old: not yet
    assert early is not None and early.healthy, early
    smp = s.take(last + 0.035)
    assert smp is not None and smp.age_s == pytest.approx(0.035)
    assert smp.problem == "stale: newest sample 55.0 ms old (20.0 ms late)"


def test_with_ref_time_the_age_is_on_the_ref_clock() -> None:
    """Lockstep under load: the wall clock runs ten times faster than the robot's; a stream
    that follows the robot's clock is healthy, one that stops is stale in robot time."""
    s = session(sample_rate_hz=1000.0, max_age_s=0.05)
    for k in range(1, 101):  # 4 records per 4 ms robot cycle, 40 ms of wall per cycle
        s.receive_datagram(rec(k), 0.01 * k)
        if k % 4 == 0:
            smp = s.take(0.01 * k, ref_time=0.001 * k)
            assert smp is not None
            assert smp.healthy and smp.age_s == 0.0, smp.problem
    smp = s.take(1.5, ref_time=0.140)  # the robot went on 40 ms, nothing new
    assert smp is not None and smp.healthy and smp.age_s == pytest.approx(0.040)
    smp = s.take(1.9, ref_time=0.160)
    assert smp is not None and smp.problem is not None and smp.problem.startswith("stale")


def test_restart_request_after_silence_only() -> None:
    s = NetFtSession(SessionConfig(silence_s=0.1))
    assert s.get_timer() is None and s.poll(10.0) is None  # not started
    s.start(0.0)
    assert s.get_timer() == pytest.approx(0.1)
    assert s.poll(0.05) is None
    again = s.poll(0.1)
    assert again is not None and decode_request(again).command is Command.START_REALTIME
    s.receive_datagram(rec(1), 0.15)
    assert s.poll(0.2) is None and s.get_timer() == pytest.approx(0.25)
    assert s.poll(0.26) is not None
    assert s.stats["start_requests"] == 3
    assert s.stop() == build_request(Command.STOP)
    assert s.get_timer() is None and s.poll(99.0) is None


def test_sample_count_goes_in_the_start_request() -> None:
    s = NetFtSession(SessionConfig(sample_count=25, start_command=Command.START_BUFFERED))
    req = decode_request(s.start(0.0))
    assert (req.command, req.sample_count) == (Command.START_BUFFERED, 25)


def test_bad_session_config_is_refused() -> None:
    with pytest.raises(ValueError, match="start_command"):
        SessionConfig(start_command=Command.STOP)
    with pytest.raises(ValueError, match="silence_s"):
        SessionConfig(silence_s=0.0)
    with pytest.raises(ValueError):
        SessionConfig(frozen_records=0)


def test_ft_backward_resets_the_clock_without_a_false_delay() -> None:
    s = session(sample_rate_hz=1000.0)
    for k in range(1, 100):
        s.receive_datagram(rec(k, ft=100_000 + k), 0.001 * k)
        s.take(0.001 * k)
    s.receive_datagram(rec(100, ft=5), 0.1)  # the box rebooted
    for k in range(101, 130):
        s.receive_datagram(rec(k, ft=k - 95), 0.001 * k)
    smp = s.take(0.129)
    assert s.stats["ft_backward"] == 1
    assert smp is not None and smp.healthy and np.isfinite(smp.lateness_s)


def test_small_step_back_after_a_start_request_is_the_new_stream() -> None:
    s = NetFtSession(SessionConfig(silence_s=0.05, reorder_window=64))
    s.start(0.0)
    for k in range(1, 101):
        s.receive_datagram(rec(k), 0.001 * k)
    assert s.poll(0.2) is not None  # silent: start again; the box counts from 1 again
    s.receive_datagram(rec(40, ft=200), 0.25)  # its first records were lost
    s.receive_datagram(rec(41, ft=201), 0.251)
    assert s.stats["stream_restarts"] == 1 and not s.drops
    s.receive_datagram(rec(39, ft=199), 0.252)  # a real reorder again
    assert s.drops["reordered"] == 1


def test_a_stuck_then_resumed_box_is_not_taken_for_a_late_one() -> None:
    s = session(sample_rate_hz=1000.0, frozen_records=3)
    for k in range(1, 101):
        s.receive_datagram(rec(k, ft=k), 0.001 * k)
        s.take(0.001 * k)
    for k in range(101, 201):  # stuck for 100 ms: ft stays at 100
        s.receive_datagram(rec(k, ft=100), 0.001 * k)
    smp = s.take(0.2)
    assert smp is not None and smp.problem is not None and smp.problem.startswith("frozen")
    for k in range(201, 260):  # resumes from 101: its clock is 100 ms behind from now on
        s.receive_datagram(rec(k, ft=k - 100), 0.001 * k)
        smp = s.take(0.001 * k)
    assert smp is not None
    assert smp.healthy, smp.problem
