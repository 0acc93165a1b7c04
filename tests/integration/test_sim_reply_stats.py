"""`forceplan sim ... --stats FILE` over real loopback UDP, answered by a minimal echo client.

The client (this test, `EgmProbe`) answers some feedbacks at once, ignores a block of them and
answers others only after a deliberate delay; the sim's statistics must show each of these.
Timing bounds are one-sided where the machine is shared: a delay the client adds is a floor.
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from forceplan.sim_robot.scenarios import write_config
from tests.harness import EgmProbe, spawn_sim

pytestmark = pytest.mark.integration

KEYS = {
    "cycles",
    "replies",
    "missed_replies",
    "missed_after_short_gap",
    "missed_before_first_reply",
    "own_missed_at_s",
    "own_missed_sent_s",
    "reply_latency_us",
}


def _read(path: Path) -> dict[str, Any]:
    data = json.loads(path.read_text())
    assert set(data) == {"arms"} and set(data["arms"]) == {"rob1"}
    arm = data["arms"]["rob1"]
    assert set(arm) == KEYS
    assert set(arm["reply_latency_us"]) == {"p50", "p99", "p999", "max", "mean"}
    lat = arm["reply_latency_us"]
    assert lat["p50"] <= lat["max"] and 0.0 < lat["mean"] <= lat["max"]
    assert arm["cycles"] == arm["replies"] + arm["missed_replies"]
    assert 0 <= arm["missed_after_short_gap"] <= arm["missed_replies"]
    assert 0 <= arm["missed_before_first_reply"] <= arm["missed_replies"]
    own = arm["missed_replies"] - arm["missed_before_first_reply"] - arm["missed_after_short_gap"]
    assert len(arm["own_missed_at_s"]) == own  # a short run lists them all
    assert len(arm["own_missed_sent_s"]) == own
    return dict(arm)


def test_real_time_replies_misses_and_latency(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "cell.toml", None)
    stats = tmp_path / "stats.json"
    answered = 0
    with EgmProbe() as probe:
        proc = spawn_sim(cfg, probe.port, "--duration", "2.0", "--stats", str(stats))
        try:
            k = 0
            while (fb := probe.recv(timeout=10.0)) is not None and k < 480:
                if k < 250:  # at once
                    probe.send(joints=fb.joints)
                    answered += 1
                elif k >= 300:  # 1 ms late: within the 4 ms cycle unless the machine is busy
                    time.sleep(1e-3)
                    probe.send(joints=fb.joints)
                    answered += 1
                k += 1  # 250 <= k < 300: no answer
            out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, err
    assert "missed replies" in out
    arm = _read(stats)
    assert 480 <= arm["cycles"] <= 501
    # the 50 ignored feedbacks are missed; on a loaded machine a delayed reply may be too
    assert 50 <= arm["missed_replies"] <= 50 + 180
    assert 250 - 25 <= arm["replies"] <= answered
    lat = arm["reply_latency_us"]
    assert 0.0 < lat["p50"] <= lat["p99"] <= lat["p999"] <= lat["max"]
    assert lat["p99"] >= 1000.0  # the delayed replies: at least the client's sleep


def test_lockstep_every_cycle_answered(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "cell.toml", None)
    stats = tmp_path / "stats.json"
    with EgmProbe() as probe:
        proc = spawn_sim(cfg, probe.port, "--lockstep", "--stats", str(stats))
        try:
            for _ in range(100):
                fb = probe.recv(timeout=10.0)
                assert fb is not None
                probe.send(joints=fb.joints)
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, err
    arm = _read(stats)
    assert arm["missed_replies"] == 0 and arm["missed_after_short_gap"] == 0
    assert 99 <= arm["replies"] <= 100
