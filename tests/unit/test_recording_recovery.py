"""A recording cut short or damaged is read up to its first bad record, never raising, and the
report says what it covers (phases, window, operator events) with a caveat for each change."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rich.console import Console

from forceplan.service.analysis.reading import has_cycles
from forceplan.service.analysis.report import print_report, report, report_folder
from forceplan.service.analysis.telemetry import CycleRecord, Recorder, read_recording
from forceplan.service.errors import UserError

DT = 0.004
TASK = "[task]\nduration = 2.0\n"


def _state(t: float) -> str:
    if t < 0.5:
        return "approach"
    if t < 0.6:
        return "contact"
    if t < 2.6:
        return "track"
    return "retract" if t < 2.8 else "done"


def _cycle(k: int) -> CycleRecord:
    t = DT * (k + 1)
    return CycleRecord(
        t=t,
        arm="rob1",
        state=_state(t),
        q=[0.0] * 6,
        q_d=[0.0] * 6,
        x=[0.9, 0.001 * t, 0.5],
        x_0=[0.9, 0.001 * t, 0.5001],
        x_d=[0.9, 0.001 * t, 0.5],
        f=[0.0, 0.0, 9.9],
        f_d=[0.0, 0.0, 10.0],
        e_f=[0.0, 0.0, 0.1],
        x_f=[0.0, 0.0, 0.0],
        outer=k % 10 == 0,
        latency_s=0.001,
    )


def _record(path: Path, n: int, events: tuple[tuple[float, str, str], ...] = ()) -> None:
    meta = {"experiment": "exp1", "outer_rate_hz": 25.0, "config_text": TASK}
    with Recorder(path, meta=meta, chunk_size=8 * 1024) as rec:
        previous = None
        for k in range(n):
            cycle = _cycle(k)
            if previous is not None and cycle.state != previous:
                detail = "task finished" if previous == "track" else ""
                rec.write_event(cycle.t, "rob1", f"{previous}->{cycle.state}", detail)
            previous = cycle.state
            rec.write_cycle(cycle)
            for t, kind, detail in events:
                if abs(t - cycle.t) < DT / 2:
                    rec.write_event(t, "rob1", kind, detail)


@pytest.fixture
def whole(tmp_path: Path) -> Path:
    path = tmp_path / "run.mcap"
    _record(path, 750)
    return path


def test_a_cut_recording_keeps_every_record_before_the_cut(whole: Path, tmp_path: Path) -> None:
    data = whole.read_bytes()
    full = len(read_recording(whole).cycles["rob1"])
    recovered = []
    for fraction in (0.3, 0.5, 0.7):  # the summary is the last ~12 %: cut before it
        cut = tmp_path / f"cut{fraction}.mcap"
        cut.write_bytes(data[: int(len(data) * fraction)])
        rec = read_recording(cut)
        assert not rec.complete
        assert rec.damage is not None and "near byte" in rec.damage
        n = len(rec.cycles["rob1"])
        assert 0 < n < full
        recovered.append(n)
    assert recovered == sorted(recovered)  # more file, more cycles


def test_damaged_bytes_stop_the_read_there(whole: Path, tmp_path: Path) -> None:
    data = bytearray(whole.read_bytes())
    at = int(len(data) * 0.4)
    data[at : at + 3000] = b"\xff" * 3000  # covers a whole chunk (about 1.2 KB each)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    rec = read_recording(bad)
    assert not rec.complete and rec.damage is not None
    assert 0 < len(rec.cycles["rob1"]) < 750


def test_a_recording_still_being_written_can_be_read(tmp_path: Path) -> None:
    path = tmp_path / "growing.mcap"
    meta = {"experiment": "exp1", "outer_rate_hz": 25.0}
    # inline: written in this process, so what is on disk at the read is known (8 KiB chunks)
    with Recorder(path, meta=meta, chunk_size=8 * 1024, inline=True) as rec:
        for k in range(500):
            rec.write_cycle(_cycle(k))
        during = read_recording(path)
        assert not during.complete
        assert 0 < len(during.cycles["rob1"]) <= 500
        assert has_cycles(path)
    assert len(read_recording(path).cycles["rob1"]) == 500


def test_not_a_recording_is_one_clear_error(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    with pytest.raises(UserError, match="not an MCAP recording"):
        read_recording(text)


def test_a_complete_untouched_run_has_no_caveat(whole: Path, tmp_path: Path) -> None:
    result = report(whole, tmp_path / "out")
    assert result.coverage is not None and result.coverage.complete
    doc = json.loads(result.metrics_path.read_text())["coverage"]
    assert doc["complete"] and doc["recording_complete"] and doc["task_finished"]
    phases = [p["state"] for p in doc["phases"]]
    assert phases == ["approach", "contact", "track", "retract", "done"]
    assert doc["window"][0] == pytest.approx(0.6, abs=DT) and doc["task_duration_s"] == 2.0
    assert doc["operator_events"] == [] and doc["caveats"] == []


def test_an_interrupted_and_altered_run_says_so_above_the_table(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    events = (  # as the daemon records them (service/runtime/control.py)
        (0.052, "link:session_started", "seqno 0"),
        (0.1, "operator:start", "accepted"),
        (1.0, "operator:pause", "accepted"),
        (1.2, "operator:resume", "accepted"),
        (1.5, "operator:set_force", "12 N"),
        (1.6, "link:session_started", "seqno 0"),
    )
    _record(path, 750, events)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])  # killed before the task's end
    result = report(cut, tmp_path / "out")
    assert result.coverage is not None and not result.coverage.complete
    caveats = " | ".join(result.coverage.caveats)
    assert "not closed" in caveats
    assert "did not run to its end" in caveats
    assert "pause at 1.0 s" in caveats and "set-force 12 N at 1.5 s" in caveats
    assert "start at" not in caveats  # starting the task changes nothing
    assert "the robot's session restarted: at 1.6 s" in caveats  # the first was no restart
    assert any("recovered" in note for note in result.notes)
    console = Console(width=200, record=True, color_system=None)
    print_report(result, console)
    text = console.export_text()
    assert text.index("caveat:") < text.index("vs paper Table 1")  # above the comparison
    told = "operator events: start at 0.1 s, pause at 1.0 s, resume at 1.2 s, set-force 12 N"
    assert told in text
    doc = json.loads(result.metrics_path.read_text())["coverage"]
    assert [e["kind"] for e in doc["operator_events"]] == [k for _, k, _ in events[1:5]]
    assert doc["complete"] is False


def test_report_never_writes_over_an_earlier_report(whole: Path, tmp_path: Path) -> None:
    assert report_folder(whole, None) == whole.parent / "report-1"
    (whole.parent / "report-1").mkdir()
    assert report_folder(whole, None) == whole.parent / "report-2"
    assert report_folder(whole, None, overwrite=True) == whole.parent
    out = tmp_path / "out"
    report(whole, out)
    with pytest.raises(UserError, match="already holds a report"):
        report_folder(whole, out)
    assert report_folder(whole, out, overwrite=True) == out
