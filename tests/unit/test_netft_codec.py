"""RDT codec and the sans-I/O box: byte layout checked with struct, not with the codec."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from forceplan.adapters.netft import (
    STATUS_SATURATED,
    Calibration,
    Command,
    RdtBox,
    RdtDecodeError,
    RdtRecord,
    build_request,
    decode_records,
    decode_request,
    encode_record,
    encode_records,
)

ADDR = ("127.0.0.1", 40000)


def test_request_bytes_are_big_endian() -> None:
    assert build_request(Command.START_REALTIME) == bytes.fromhex("1234000200000000")
    assert build_request(Command.START_BUFFERED, 10) == bytes.fromhex("123400030000000a")
    assert build_request(Command.STOP) == bytes.fromhex("1234000000000000")
    assert build_request(0x0042) == bytes.fromhex("1234004200000000")
    assert build_request(Command.RESET_LATCH, 0xFFFFFFFF) == bytes.fromhex("12340041ffffffff")
    assert build_request(Command.START_MULTI_UNIT)[2:4] == b"\x00\x04"


def test_request_builder_refuses_bad_values() -> None:
    with pytest.raises(ValueError):
        build_request(0x0099)
    with pytest.raises(ValueError, match="sample_count"):
        build_request(Command.START_REALTIME, 2**32)
    with pytest.raises(ValueError, match="sample_count"):
        build_request(Command.START_REALTIME, -1)


def test_decode_request_round_trip_and_reasons() -> None:
    req = decode_request(build_request(Command.START_BUFFERED, 7))
    assert (req.command, req.sample_count) == (Command.START_BUFFERED, 7)
    cases = {
        b"": "empty",
        b"\x12\x34\x00\x02": "length",
        bytes.fromhex("4321000200000000"): "header",
        bytes.fromhex("1234007700000000"): "command",
    }
    for data, reason in cases.items():
        with pytest.raises(RdtDecodeError) as info:
            decode_request(data)
        assert info.value.reason == reason


def test_record_layout_matches_struct() -> None:
    rec = RdtRecord(7, 123456, 0x80000001, (1_000_000, -2_500_000, 3, -4, 5, -(2**31)))
    data = encode_record(rec)
    assert len(data) == 36
    assert struct.unpack("!IIIiiiiii", data) == (7, 123456, 0x80000001, *rec.counts)
    assert decode_records(data) == [rec]


def test_counts_to_si_use_the_calibration() -> None:
    rec = RdtRecord(1, 1, 0, (1_000_000, -2_000_000, 500, 1_000, -250_000, 0))
    w = rec.wrench(Calibration(counts_per_force=1e6, counts_per_torque=1e3))
    np.testing.assert_allclose(w, [1.0, -2.0, 5e-4, 1.0, -250.0, 0.0], rtol=0, atol=1e-12)


def test_calibration_refuses_bad_counts() -> None:
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="counts_per_force"):
            Calibration(counts_per_force=bad)


def test_buffered_datagram_decodes_every_record_in_order() -> None:
    recs = [RdtRecord(i, 10 + i, 0, (i, -i, 2 * i, 0, 0, i)) for i in range(1, 6)]
    data = encode_records(recs)
    assert len(data) == 5 * 36
    assert decode_records(data) == recs


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "empty"),
        (b"\x00" * 35, "length"),
        (b"\x00" * 37, "length"),
        (b"\0" * 36 * 1025, "oversized"),
    ],
)
def test_bad_record_datagrams_name_the_reason(data: bytes, reason: str) -> None:
    with pytest.raises(RdtDecodeError) as info:
        decode_records(data)
    assert info.value.reason == reason


def test_box_streams_to_the_requester_with_sequences_from_one() -> None:
    box = RdtBox(Calibration())
    _, out = box.sample([1.0, 0, 0, 0, 0, 0])
    assert out == []  # nobody asked: sampled, not sent
    box.receive_request(build_request(Command.START_REALTIME), ADDR)
    sent = [box.sample([0.5 * k, 0, 0, 0, 0, 0.001 * k])[1] for k in range(3)]
    assert all(len(o) == 1 and o[0][1] == ADDR for o in sent)
    recs = [decode_records(o[0][0])[0] for o in sent]
    assert [r.rdt_sequence for r in recs] == [1, 2, 3]
    assert [r.ft_sequence for r in recs] == [2, 3, 4]  # the unsent sample counted too
    assert recs[2].counts == (1_000_000, 0, 0, 0, 0, 2_000)


def test_box_sample_count_buffered_and_stop() -> None:
    box = RdtBox(Calibration(), records_per_packet=3)
    box.receive_request(build_request(Command.START_BUFFERED, 5), ADDR)
    packets = [p for _ in range(8) for p in box.sample(np.zeros(6))[1]]
    assert [len(decode_records(d)) for d, _ in packets] == [3, 2]  # 5 records, then it stops
    assert not box.streaming
    box.receive_request(build_request(Command.START_REALTIME), ADDR)
    assert box.sample(np.zeros(6))[1]
    box.receive_request(build_request(Command.STOP), ("10.0.0.9", 1))
    assert box.sample(np.zeros(6))[1] == []


def test_box_bias_saturation_latch_and_frozen() -> None:
    box = RdtBox(Calibration())
    box.receive_request(build_request(Command.START_REALTIME), ADDR)
    box.sample([2.0, 0, 0, 0, 0, 0])
    box.receive_request(build_request(Command.SET_BIAS), ADDR)
    s, _ = box.sample([2.5, 0, 0, 0, 0, 0])
    assert s.record.counts[0] == 500_000 and s.wrench[0] == pytest.approx(0.5)
    s, _ = box.sample([5000.0, 0, 0, 0, 0, 0])  # beyond int32 counts
    assert s.record.counts[0] == 2**31 - 1 and s.record.status & STATUS_SATURATED
    s, _ = box.sample([0.0] * 6)
    assert s.record.status & STATUS_SATURATED  # latched
    frozen, _ = box.sample([9.0] * 6, frozen=True)
    assert frozen.record.ft_sequence == s.record.ft_sequence
    assert frozen.record.counts == s.record.counts
    box.receive_request(build_request(Command.RESET_LATCH), ADDR)
    assert box.sample([0.0] * 6)[0].record.status == 0
    assert box.receive_request(b"junk", ADDR) is None and box.drops["length"] == 1
