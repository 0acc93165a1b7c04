"""Property tests: RDT decoders return records or raise RdtDecodeError; the session and the
box never raise on any bytes and count every drop; codec round trips are exact."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forceplan.adapters.netft import (
    Calibration,
    NetFtSession,
    RdtBox,
    RdtDecodeError,
    RdtRecord,
    SessionConfig,
    decode_records,
    decode_request,
    encode_records,
)

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

u32 = st.integers(0, 2**32 - 1)
i32 = st.integers(-(2**31), 2**31 - 1)
records = st.builds(RdtRecord, u32, u32, u32, st.tuples(i32, i32, i32, i32, i32, i32))
blobs = st.binary(max_size=400)


@SETTINGS
@given(st.lists(records, min_size=1, max_size=20))
def test_records_round_trip_exactly(recs: list[RdtRecord]) -> None:
    data = encode_records(recs)
    assert len(data) == 36 * len(recs)
    assert decode_records(data) == recs
    assert struct.unpack_from("!I", data, 36 * (len(recs) - 1))[0] == recs[-1].rdt_sequence


@SETTINGS
@given(blobs)
def test_decoders_raise_only_their_error(data: bytes) -> None:
    for decode in (decode_records, decode_request):
        try:
            decode(data)
        except RdtDecodeError as exc:
            assert exc.reason in {"empty", "length", "oversized", "header", "command"}


@SETTINGS
@given(st.lists(st.one_of(blobs, st.lists(records, min_size=1, max_size=4).map(encode_records))))
def test_session_never_raises_and_counts_everything(datagrams: list[bytes]) -> None:
    s = NetFtSession(SessionConfig(calibration=Calibration(1e6, 1e3)))
    s.start(0.0)
    accepted = 0
    for k, d in enumerate(datagrams):
        accepted += s.receive_datagram(d, 0.001 * k)
        smp = s.take(0.001 * k)
        if smp is not None:
            assert smp.wrench.shape == (6,) and np.isfinite(smp.wrench).all()
            assert np.isfinite(smp.mean).all() and smp.age_s >= 0.0
    bad = sum(s.drops.values())
    total_records = sum(len(d) // 36 for d in datagrams if d and len(d) % 36 == 0)
    assert accepted == s.stats["records"]
    dropped_records = s.drops["duplicate"] + s.drops["reordered"]
    assert accepted + dropped_records == total_records
    assert bad >= dropped_records


@SETTINGS
@given(st.lists(blobs, max_size=30), st.lists(st.floats(-1e4, 1e4), min_size=6, max_size=6))
def test_box_never_raises_on_any_request(requests: list[bytes], w: list[float]) -> None:
    box = RdtBox(Calibration(), records_per_packet=3)
    for d in requests:
        box.receive_request(d, ("127.0.0.1", 1))
        sample, out = box.sample(w)
        for data, _ in out:
            recs = decode_records(data)
            assert recs[-1] == sample.record  # a packet goes out with its newest record
            assert [r.rdt_sequence for r in recs] == list(
                range(recs[0].rdt_sequence, recs[0].rdt_sequence + len(recs))
            )
        assert np.isfinite(sample.wrench).all()
