"""Unit tests for forceplan.service.analysis.telemetry: MCAP round trip, completeness, schema."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from forceplan.service.analysis.telemetry import CycleRecord, CycleTable, Recorder, read_recording


def make_record(k: int, arm: str = "rob1", **over: object) -> CycleRecord:
    t = 0.004 * k
    base: dict[str, object] = {
        "t": t,
        "arm": arm,
        "state": "track" if k >= 5 else "approach",
        "q": [0.1 * k + j for j in range(6)],
        "q_d": [0.1 * k + j + 0.01 for j in range(6)],
        "x": [0.9 + 0.001 * k, 0.0, 0.5],
        "x_0": [0.9 + 0.001 * k, 0.0001, 0.5],
        "x_d": [0.9 + 0.001 * k, 0.0001, 0.499],
        "f": [0.0, 0.0, 9.0 + 0.01 * k],
        "f_d": [0.0, 0.0, 10.0],
        "e_f": [0.0, 0.0, 1.0 - 0.01 * k],
        "x_f": [0.0, 0.0, -0.001],
        "outer": k % 10 == 0,
        "latency_s": 1e-4 * (k % 7),
        "extra": {"k": float(k)},
    }
    base.update(over)
    return CycleRecord(**base)  # type: ignore[arg-type]


META = {"experiment": "exp1", "outer_rate_hz": 25.0, "config": "[cell]\nname = 'cell1'\n"}


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    recs = [make_record(k) for k in range(40)]
    with Recorder(path, meta=META) as rec:
        for r in recs:
            rec.write_cycle(r)
        rec.write_event(0.02, "rob1", "state", "approach -> track")
        rec.write_cycle(make_record(3, arm="rob2"))
        assert rec.cycles_written == 41
    out = read_recording(path)
    assert out.complete
    assert out.meta == META
    assert set(out.cycles) == {"rob1", "rob2"}
    table = out.cycles["rob1"]
    assert len(table) == 40
    expected = CycleTable.from_records(recs)
    np.testing.assert_allclose(table.t, [r.t for r in recs])
    for name in ("q", "q_d", "x", "x_0", "x_d", "f", "f_d", "e_f", "x_f", "latency_s"):
        np.testing.assert_array_equal(getattr(table, name), getattr(expected, name), err_msg=name)
    assert table.q.shape == (40, 6) and table.x.shape == (40, 3)
    assert table.state.tolist() == [r.state for r in recs]
    assert table.outer.tolist() == [r.outer for r in recs]
    np.testing.assert_array_equal(table.extra["k"], np.arange(40.0))
    assert len(out.cycles["rob2"]) == 1
    assert [(e.t, e.arm, e.kind, e.detail) for e in out.events] == [
        (0.02, "rob1", "state", "approach -> track")
    ]


def test_readable_by_plain_mcap_reader_with_schema(tmp_path: Path) -> None:
    """A reader that knows only the file decodes it: the cycle channel is ROS 1 with its
    ros1msg schema in the file, which the rosbags library (not ours) turns into a decoder."""
    path = tmp_path / "run.mcap"
    with Recorder(path, meta=META) as rec:
        for k in range(10):
            rec.write_cycle(make_record(k))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 11  # meta + 10 cycles
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) >= {"/meta", "/events", "/rob1/cycle"}
        ch = topics["/rob1/cycle"]
        assert ch.message_encoding == "ros1"
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "ros1msg" and schema.name == "forceplan/Cycle"
        events_schema = summary.schemas[topics["/events"].schema_id]
        assert events_schema.encoding == "jsonschema"
        assert json.loads(events_schema.data)["required"] == ["t", "arm", "kind", "detail"]
        msgs = list(reader.iter_messages(topics=["/rob1/cycle"]))
    assert [m.log_time for _, _, m in msgs] == [round(0.004 * k * 1e9) for k in range(10)]
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.data.decode(), "forceplan/msg/Cycle"))
    decoded: Any = store.deserialize_ros1(msgs[3][2].data, "forceplan/msg/Cycle")  # dynamic
    want = make_record(3)
    assert decoded.arm == "rob1" and decoded.state == want.state and decoded.t == want.t
    np.testing.assert_array_equal(decoded.q, want.q)
    np.testing.assert_array_equal(decoded.x_d, want.x_d)
    assert bool(decoded.outer) == want.outer and decoded.latency_s == want.latency_s
    assert list(decoded.extra_names) == ["k"] and list(decoded.extra_values) == [3.0]
    # the first message in the file is /meta
    with open(path, "rb") as f:
        _s, ch0, m0 = next(iter(make_reader(f).iter_messages(log_time_order=False)))
    assert ch0.topic == "/meta" and json.loads(m0.data)["experiment"] == "exp1"


def test_file_complete_after_exception_in_with(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError, match="boom"), Recorder(path, meta=META) as rec:
        for k in range(25):
            rec.write_cycle(make_record(k))
        raise RuntimeError("boom")
    assert rec.closed
    rec.close()  # idempotent
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 26
    out = read_recording(path)
    assert out.complete and len(out.cycles["rob1"]) == 25
    with pytest.raises(RuntimeError, match="closed"):
        rec.write_cycle(make_record(1))


def test_non_finite_values_round_trip(tmp_path: Path) -> None:
    """Cycles are binary: NaN and infinities come back as they were; in JSON events they are
    null (strict JSON) and read back as NaN."""
    path = tmp_path / "nan.mcap"
    bad = make_record(1, f=[math.nan, 1.0, math.inf], latency_s=math.nan)
    with Recorder(path, meta=META) as rec:
        rec.write_cycle(bad)
        rec.write_cycle(make_record(2, extra={"other": 2.0}))
        rec.write_event(math.nan, "rob1", "fault", "force signal lost")
    with open(path, "rb") as f:
        raw = [m.data for _, _, m in make_reader(f).iter_messages(topics=["/events"])]
    assert b"NaN" not in raw[0] and json.loads(raw[0])["t"] is None
    out = read_recording(path)
    table = out.cycles["rob1"]
    assert math.isnan(table.f[0, 0]) and table.f[0, 1] == 1.0 and table.f[0, 2] == math.inf
    assert math.isnan(table.latency_s[0])
    assert math.isnan(out.events[0].t)
    # extras missing in a row read back as NaN
    assert table.extra["k"][0] == 1.0 and math.isnan(table.extra["k"][1])
    assert math.isnan(table.extra["other"][0]) and table.extra["other"][1] == 2.0


def test_numpy_inputs_are_accepted(tmp_path: Path) -> None:
    path = tmp_path / "np.mcap"
    r = make_record(1, q=np.arange(6.0), x=np.array([1.0, 2.0, 3.0]), latency_s=np.float64(0.5))
    with Recorder(path, meta={**META, "gains": np.array([0.1, 0.2])}) as rec:
        rec.write_cycle(r)
    out = read_recording(path)
    np.testing.assert_array_equal(out.cycles["rob1"].q[0], np.arange(6.0))
    assert out.cycles["rob1"].latency_s[0] == 0.5
    assert out.meta["gains"] == [0.1, 0.2]


def test_select_and_empty_table() -> None:
    table = CycleTable.from_records([make_record(k) for k in range(10)])
    sub = table.select(table.state == "track")
    assert len(sub) == 5 and sub.q.shape == (5, 6)
    np.testing.assert_array_equal(sub.extra["k"], np.arange(5.0, 10.0))
    empty = CycleTable.from_records([], arm="rob1")
    assert len(empty) == 0 and empty.q.shape == (0, 6) and empty.x.shape == (0, 3)
