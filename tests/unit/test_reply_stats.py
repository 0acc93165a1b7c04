"""Unit tests of the sim's robot-side reply bookkeeping (forceplan.sim_robot.reply_stats)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceplan.sim_robot.reply_stats import LatencyHistogram, ReplyStats

CYCLE = 0.004


def test_replies_misses_and_latency() -> None:
    stats = ReplyStats(["rob1"])
    for k in range(100):
        t = k * CYCLE
        stats.sent(0, t)
        if k % 10 != 9:  # every tenth feedback goes unanswered
            stats.arrived(0, t + 250e-6)
            stats.arrived(0, t + 900e-6)  # a second datagram for the same cycle: not a reply
    arm = stats.summary()["arms"]["rob1"]
    # the 100th feedback is unanswered when the run ends: its fate is unknown, not counted
    assert arm["cycles"] == 99 and arm["replies"] == 90 and arm["missed_replies"] == 9
    assert arm["reply_latency_us"] == {
        "p50": 250.0,
        "p99": 250.0,
        "p999": 250.0,
        "max": 250.0,
        "mean": 250.0,
    }


def test_a_reply_read_after_the_next_send_counts_for_its_own_cycle() -> None:
    """Kernel timestamps show it arrived before the next send: the previous cycle's reply."""
    stats = ReplyStats(["rob1"])
    stats.sent(0, 0.0)
    stats.sent(0, 0.004)
    stats.arrived(0, 0.003)  # read late, arrived in time
    stats.arrived(0, 0.0041)
    stats.sent(0, 0.008)
    arm = stats.summary()["arms"]["rob1"]
    assert arm["replies"] == 2 and arm["missed_replies"] == 0 and arm["cycles"] == 2
    assert arm["reply_latency_us"]["max"] == pytest.approx(3000.0)
    assert arm["reply_latency_us"]["mean"] == pytest.approx((3000.0 + 100.0) / 2)


def test_late_reply_is_a_miss_and_answers_the_next_cycle() -> None:
    stats = ReplyStats(["rob1"])
    stats.sent(0, 0.0)
    stats.sent(0, 0.004)
    stats.arrived(0, 0.005)  # 5 ms after the first: after the second send
    stats.sent(0, 0.008)
    arm = stats.summary()["arms"]["rob1"]
    assert arm["missed_replies"] == 1 and arm["replies"] == 1
    assert arm["reply_latency_us"]["p50"] == pytest.approx(1000.0)


def test_misses_after_the_sim_caught_up_are_counted_apart() -> None:
    """A late sim sends two feedbacks 0.3 ms apart: a reply to the second only (newest wins)
    misses the first, and that miss is the sim's lateness, not the sensor's."""
    stats = ReplyStats(["rob1"], CYCLE)
    stats.sent(0, 0.000)
    stats.arrived(0, 0.0005)
    stats.sent(0, 0.0070)  # 3 ms late
    stats.sent(0, 0.0073)  # caught up: the next one 0.3 ms later
    stats.arrived(0, 0.0078)  # one reply, after the second
    stats.sent(0, 0.0120)
    stats.sent(0, 0.0160)  # nothing came for 0.0120: a plain miss
    stats.sent(0, 0.0161)  # 0.0160 got nothing in its short window; 0.0161: fate unknown
    arm = stats.summary()["arms"]["rob1"]
    assert arm["missed_replies"] == 3  # 0.0070 (short), 0.0120 (not short), 0.0160 (short)
    assert arm["missed_after_short_gap"] == 2
    assert ReplyStats(["rob1"]).summary()["arms"]["rob1"]["missed_after_short_gap"] == 0


def test_a_sim_preempted_while_it_sent_owns_the_miss() -> None:
    """The sim stamped its send at 0.004 but its send returned only at 0.0078 (a busy
    process took the core in between): the sensor had 0.2 ms before the next feedback, and
    the miss counts as the sim's short gap, not as the sensor's own."""
    stats = ReplyStats(["rob1"], CYCLE)
    stats.sent(0, 0.000, handed_over=0.00002)
    stats.arrived(0, 0.0005)
    stats.sent(0, 0.004, handed_over=0.0078)
    stats.sent(0, 0.0080, handed_over=0.00802)  # on schedule: the reply to 0.004 not yet in
    stats.arrived(0, 0.0081)
    stats.sent(0, 0.0120)
    arm = stats.summary()["arms"]["rob1"]
    assert arm["missed_replies"] == 1 and arm["missed_after_short_gap"] == 1
    assert arm["own_missed_at_s"] == []


def test_misses_before_the_sensor_first_answered_are_counted_apart() -> None:
    """A sensor that admits a robot after 3 feedbacks leaves the first 2 unanswered; a miss
    after its first reply is the loop's, whenever it comes."""
    stats = ReplyStats(["rob1"], CYCLE)
    for k in range(6):
        stats.sent(0, k * CYCLE)
        if k not in (0, 1, 4):
            stats.arrived(0, k * CYCLE + 300e-6)
    stats.sent(0, 6 * CYCLE)
    arm = stats.summary()["arms"]["rob1"]
    assert arm["missed_replies"] == 3 and arm["missed_before_first_reply"] == 2
    assert arm["own_missed_at_s"] == [None]  # no robot times given: the one own miss, unnamed
    unanswered = ReplyStats(["rob1"], CYCLE)
    for k in range(3):
        unanswered.sent(0, k * CYCLE)  # the last one's fate unknown: 2 missed, both early
    assert unanswered.summary()["arms"]["rob1"]["missed_before_first_reply"] == 2


def test_the_sensor_s_own_misses_are_listed_by_robot_time_and_send_time() -> None:
    """To be found in the sensor's own records: neither the early nor the short-gap ones."""
    stats = ReplyStats(["rob1"], CYCLE)
    for k in range(8):
        stats.sent(0, k * CYCLE, 10.0 + k * CYCLE)
        if k not in (0, 3, 5):  # 0: before the first reply; 3 and 5: the sensor's own
            stats.arrived(0, k * CYCLE + 300e-6)
    stats.sent(0, 8 * CYCLE, 10.0 + 8 * CYCLE)
    arm = stats.summary()["arms"]["rob1"]
    assert arm["missed_replies"] == 3 and arm["own_missed_at_s"] == [10.012, 10.02]
    assert arm["own_missed_sent_s"] == [0.012, 0.02]  # the monotonic times they left at


def test_arms_are_independent_and_empty_arms_have_no_latency() -> None:
    stats = ReplyStats(["rob1", "rob2"])
    for k in range(5):
        stats.sent(0, k * CYCLE)
        stats.sent(1, k * CYCLE)
        stats.arrived(0, k * CYCLE + 1e-4)
    stats.sent(0, 5 * CYCLE)
    stats.sent(1, 5 * CYCLE)
    arms = stats.summary()["arms"]
    assert arms["rob1"]["missed_replies"] == 0 and arms["rob1"]["replies"] == 5
    assert arms["rob2"]["missed_replies"] == 5 and arms["rob2"]["replies"] == 0
    assert arms["rob2"]["reply_latency_us"] == {
        "p50": None,
        "p99": None,
        "p999": None,
        "max": None,
        "mean": None,
    }


def test_arrival_before_any_send_is_ignored() -> None:
    stats = ReplyStats(["rob1"])
    stats.arrived(0, 1.0)
    assert stats.summary()["arms"]["rob1"]["replies"] == 0


def test_histogram_percentiles_against_numpy() -> None:
    rng = np.random.default_rng(0)
    values = rng.lognormal(mean=math.log(200e-6), sigma=1.0, size=50_000)
    h = LatencyHistogram()
    for v in values:
        h.add(float(v))
    for p in (50.0, 99.0, 99.9):
        exact = float(np.percentile(values * 1e6, p, method="inverted_cdf"))
        assert h.percentile(p) == pytest.approx(exact, rel=0.005, abs=1.0)
    assert h.max_us == pytest.approx(float(values.max()) * 1e6)
    assert h.counts.nbytes < 64 * 1024  # bounded, whatever the run's length


def test_histogram_buckets_cover_the_range_in_order() -> None:
    previous = -1.0
    for us in [0, 1, 255, 256, 257, 511, 512, 10_000, 10**6, 10**9, 2**40]:
        index = LatencyHistogram.bucket(us)
        value = LatencyHistogram.bucket_value(index)
        assert value >= previous
        assert value == pytest.approx(us, rel=0.004, abs=0.5)
        previous = value
    h = LatencyHistogram()
    h.add(-1.0)
    h.add(math.nan)
    assert h.total == 2 and h.percentile(50.0) == 0.0
