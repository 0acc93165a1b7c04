"""The recording's parts without the writer process: the binary cycle codec, the frame stream,
segments (flush and rotation with a virtual clock) and reading older JSON recordings."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import Writer

from forceplan.service.analysis.cycle_codec import CycleEncoder, decode_cycle, peek_time_and_arm
from forceplan.service.analysis.recorder import Recorder
from forceplan.service.analysis.recording_writer import (
    KIND_CYCLE,
    KIND_EVENT,
    KIND_META,
    KIND_ROTATE,
    FrameReader,
    Rotation,
    SegmentWriter,
    frame,
)
from forceplan.service.analysis.telemetry import read_recording, recording_segments
from tests.unit.test_telemetry import META, make_record


def test_codec_round_trip_and_size() -> None:
    enc = CycleEncoder()
    rec = make_record(7, extra={"a": 1.5, "b": -2.0})
    data = enc.encode(rec)
    assert len(data) < 400  # compact: the pipe holds about nine seconds of them
    assert peek_time_and_arm(data) == (rec.t, "rob1")
    d = decode_cycle(data)
    assert d["q"] == rec.q and d["x_f"] == rec.x_f and d["state"] == rec.state
    assert d["outer"] == rec.outer and d["latency_s"] == rec.latency_s
    assert d["extra"] == {"a": 1.5, "b": -2.0}
    assert enc.encode(rec) == data  # the cached strings change nothing


def test_codec_rejects_wrong_widths_and_garbage() -> None:
    enc = CycleEncoder()
    with pytest.raises(ValueError, match="'q' has 5 values"):
        enc.encode(make_record(1, q=[0.0] * 5))
    with pytest.raises(ValueError, match="cycle record"):
        enc.encode(make_record(1, latency_s="slow"))
    with pytest.raises(ValueError, match="not a forceplan/Cycle"):
        decode_cycle(b"\x00\x01\x02")


def test_frames_split_anywhere() -> None:
    stream = frame(KIND_META, b"{}") + frame(KIND_CYCLE, b"x" * 300) + frame(KIND_ROTATE, b"")
    reader = FrameReader()
    got = []
    for i in range(0, len(stream), 7):
        got += list(reader.feed(stream[i : i + 7]))
    assert got == [(KIND_META, b"{}"), (KIND_CYCLE, b"x" * 300), (KIND_ROTATE, b"")]
    assert reader.pending == 0
    with pytest.raises(ValueError, match="bad frame length"):
        list(FrameReader().feed(b"\x00\x00\x00\x00\x43"))


def _writer(tmp_path: Path, rotation: Rotation | None = None) -> SegmentWriter:
    w = SegmentWriter(tmp_path / "run.mcap", now=0.0, flush_s=0.5, rotation=rotation)
    w.handle(KIND_META, json.dumps(META).encode(), 0.0)
    return w


def test_chunks_are_flushed_within_the_flush_period(tmp_path: Path) -> None:
    """Without close, what the file holds after a flush tick is readable (a killed writer)."""
    w = _writer(tmp_path)
    enc = CycleEncoder()
    for k in range(100):
        w.handle(KIND_CYCLE, enc.encode(make_record(k)), 0.004 * k)
    w.tick(0.4)  # not yet due: nothing but the header and the schemas on disk
    first = (tmp_path / "run.mcap").stat().st_size
    w.tick(0.6)
    assert (tmp_path / "run.mcap").stat().st_size > first
    out = read_recording(tmp_path / "run.mcap")  # the file is not finished
    assert not out.complete and len(out.cycles["rob1"]) == 100 and out.meta == META
    w.close()
    assert read_recording(tmp_path / "run.mcap").complete


def test_rotation_on_request_by_size_and_by_age(tmp_path: Path) -> None:
    w = _writer(tmp_path, Rotation(max_bytes=20_000, max_age_s=60.0))
    enc = CycleEncoder()
    w.handle(KIND_ROTATE, b"task", 0.0)  # no cycle yet: no empty segment
    k = 0
    for _ in range(50):
        w.handle(KIND_CYCLE, enc.encode(make_record(k)), 0.1)
        k += 1
    w.handle(KIND_ROTATE, b"task 2", 0.2)
    for _ in range(1000):  # about 250 kB of records: a few size rotations (chunks of 64 kB)
        w.handle(KIND_CYCLE, enc.encode(make_record(k)), 1.0)
        w.tick(1.0)
        k += 1
    w.handle(
        KIND_EVENT, json.dumps({"t": 9.0, "arm": "rob1", "kind": "k", "detail": ""}).encode(), 1
    )
    w.tick(2.0)  # flushed (a size rotation, perhaps)
    w.handle(KIND_CYCLE, enc.encode(make_record(k)), 2.0)  # a small segment now
    w.tick(100.0)  # past the maximum age: the next record starts a segment
    w.tick(101.0)  # nothing new: no empty segment
    w.handle(KIND_CYCLE, enc.encode(make_record(k + 1)), 101.0)
    w.close()
    files = recording_segments(tmp_path / "run.mcap")
    assert files == w.files and len(files) >= 4
    reasons, total = [], 0
    for i, path in enumerate(files):
        rec = read_recording(path)
        assert rec.complete and rec.meta["experiment"] == "exp1"
        if i:
            assert rec.meta["segment"] == i and rec.meta["previous_segment"] == files[i - 1].name
            reasons.append(rec.meta["segment_reason"])
        total += len(rec.cycles["rob1"])
    assert total == 1052
    assert reasons[0] == "task 2" and "size" in reasons and reasons[-1] == "age"


def test_inline_recorder_counts_bad_records(tmp_path: Path) -> None:
    with Recorder(tmp_path / "run.mcap", meta=META, inline=True) as rec:
        rec.write_cycle(make_record(1))
        rec.write_cycle(make_record(2, x=[0.0]))  # wrong width: dropped, counted, no raise
        rec.write_cycle(make_record(3))
    assert rec.drops == {"bad_record": 1} and rec.cycles_written == 2
    assert len(read_recording(tmp_path / "run.mcap").cycles["rob1"]) == 2


def test_bad_meta_and_unwritable_path_fail_in_the_constructor(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="not JSON serialisable"):
        Recorder(tmp_path / "a.mcap", meta={"x": object()})
    with pytest.raises(OSError):
        Recorder(tmp_path / "missing" / "a.mcap", meta=META)


def test_older_json_recordings_still_read(tmp_path: Path) -> None:
    """The recordings written before the binary records: JSON cycles, null for non-finite."""
    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="forceplan", library="forceplan")
        sid = w.register_schema(name="forceplan.Cycle", encoding="jsonschema", data=b"{}")
        meta = w.register_channel(topic="/meta", message_encoding="json", schema_id=sid)
        cyc = w.register_channel(topic="/rob1/cycle", message_encoding="json", schema_id=sid)
        w.add_message(meta, log_time=0, data=json.dumps(META).encode(), publish_time=0)
        for k in range(3):
            r = make_record(k)
            d = {f.name: getattr(r, f.name) for f in fields(r)}
            d["f"] = [None, 1.0, 2.0]
            w.add_message(cyc, log_time=k, data=json.dumps(d).encode(), publish_time=k)
        finish: Any = w.finish  # untyped in mcap
        finish()
    out = read_recording(path)
    assert out.complete and out.meta == META and len(out.cycles["rob1"]) == 3
    assert math.isnan(out.cycles["rob1"].f[0, 0]) and out.cycles["rob1"].f[0, 1] == 1.0
