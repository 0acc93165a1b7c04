"""The recorder with its writer process: a stalled writer costs the loop nothing (records are
dropped and counted), a killed daemon leaves a complete file, a killed writer loses under a
second, and rotation yields complete files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from forceplan.service.analysis.telemetry import Recorder, read_recording, recording_segments
from tests.integration.processes import REPO
from tests.unit.test_telemetry import META, make_record

pytestmark = pytest.mark.integration

# A stand-in for the daemon: records at 250 Hz (robot time = wall time) until killed.
LOOP = """
import sys, time
from pathlib import Path
from forceplan.service.analysis.telemetry import Recorder
from tests.unit.test_telemetry import make_record
rec = Recorder(Path(sys.argv[1]), meta={"experiment": "kill"})
print(rec.writer_pid, flush=True)
t0, k = time.monotonic(), 0
while True:
    rec.write_cycle(make_record(k))
    k += 1
    if k == 500:
        print("2s", flush=True)
    time.sleep(max(0.0, t0 + k * 0.004 - time.monotonic()))
"""


def test_a_stalled_writer_drops_records_and_never_blocks(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    n = 20_000  # about 7 MB of records: far more than the pipe holds
    with Recorder(path, meta=META) as rec:
        assert rec.writer_pid is not None
        os.kill(rec.writer_pid, signal.SIGSTOP)
        try:
            for k in range(n):  # would hang here (pytest's timeout) if a write blocked
                rec.write_cycle(make_record(k))
        finally:
            os.kill(rec.writer_pid, signal.SIGCONT)
        assert rec.drops["queue_full"] > 0
        assert rec.cycles_written + rec.drops["queue_full"] == n
        written = rec.cycles_written
    out = read_recording(path)
    assert out.complete and len(out.cycles["rob1"]) == written


def _run_loop_and_kill(tmp_path: Path, *, writer_too: bool) -> tuple[Path, float]:
    path = tmp_path / "run.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", LOOP, str(path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout is not None
        writer = int(proc.stdout.readline())
        assert proc.stdout.readline().strip() == "2s"
        time.sleep(1.0)
        if writer_too:
            os.kill(writer, signal.SIGKILL)
        killed_at = time.monotonic()
        proc.kill()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # the writer finishes (or is dead): wait for the file to stop changing
    deadline = killed_at + 30
    while time.monotonic() < deadline and not writer_too:
        try:
            os.kill(writer, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    return path, killed_at


def test_sigkill_of_the_daemon_leaves_a_complete_file(tmp_path: Path) -> None:
    path, _ = _run_loop_and_kill(tmp_path, writer_too=False)
    out = read_recording(path)
    assert out.complete and out.meta["experiment"] == "kill"
    assert len(out.cycles["rob1"]) >= 500  # all of it: the writer drained the pipe


def test_sigkill_of_daemon_and_writer_loses_under_a_second(tmp_path: Path) -> None:
    path, _ = _run_loop_and_kill(tmp_path, writer_too=True)
    out = read_recording(path)
    assert not out.complete and out.meta["experiment"] == "kill"
    table = out.cycles["rob1"]
    # at least 3 s were written (2 s, then 1 s of sleep): under a second may be missing
    assert table.t[-1] >= 2.0 and len(table) >= 500
    assert list(table.t) == sorted(table.t)


def test_rotation_through_the_writer_process(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, meta=META) as rec:
        for k in range(100):
            rec.write_cycle(make_record(k))
        rec.rotate("task 2")
        rec.write_event(0.5, "rob1", "idle->approach", "start")
        for k in range(100, 150):
            rec.write_cycle(make_record(k))
    files = recording_segments(path)
    assert [f.name for f in files] == ["run.mcap", "run-001.mcap"]
    first, second = (read_recording(f) for f in files)
    assert first.complete and second.complete
    assert len(first.cycles["rob1"]) == 100 and len(second.cycles["rob1"]) == 50
    assert second.meta["segment_reason"] == "task 2" and second.events[0].detail == "start"
