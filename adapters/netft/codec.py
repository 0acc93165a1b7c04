"""ATI Net F/T Raw Data Transfer (RDT) codec: bytes <-> values, no sockets, no clock.

Wire format (UDP, big-endian, see ``/work/shared/NETFT.md``):

- request, client -> box, 8 bytes: ``uint16 header = 0x1234``, ``uint16 command``,
  ``uint32 sample_count`` (0 = stream until stopped);
- record, box -> client, 36 bytes: ``uint32 rdt_sequence``, ``uint32 ft_sequence``,
  ``uint32 status``, six ``int32`` counts ``Fx Fy Fz Tx Ty Tz``. A buffered datagram carries
  several records back to back.

This is the only place counts are turned into SI: force = counts / counts_per_force (N),
torque = counts / counts_per_torque (N·m), both taken from config (the box's calibration).

Decoding raises :class:`RdtDecodeError` with a short, stable ``reason``:

``"empty"``      zero-length datagram
``"length"``     a record datagram whose length is not a positive multiple of 36, or a request
                 that is not 8 bytes
``"oversized"``  more than :data:`MAX_RECORDS` records in one datagram
``"header"``     a request whose header is not 0x1234
``"command"``    a request with an unknown command
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "HEADER",
    "I32_MAX",
    "I32_MIN",
    "MAX_RECORDS",
    "RDT_PORT",
    "RECORD_SIZE",
    "REQUEST_SIZE",
    "Calibration",
    "Command",
    "RdtDecodeError",
    "RdtRecord",
    "RdtRequest",
    "build_request",
    "decode_records",
    "decode_request",
    "encode_record",
    "encode_records",
]

FloatArray = NDArray[np.float64]
Counts = tuple[int, int, int, int, int, int]

RDT_PORT: Final = 49152
HEADER: Final = 0x1234
REQUEST_SIZE: Final = 8
RECORD_SIZE: Final = 36
MAX_RECORDS: Final = 1024  # 36 KiB: far above any buffered packet, below a UDP datagram
_U32: Final = 2**32
I32_MIN: Final = -(2**31)
I32_MAX: Final = 2**31 - 1

_REQUEST = struct.Struct(">HHI")
_RECORD = struct.Struct(">III6i")


class Command(IntEnum):
    """RDT request commands."""

    STOP = 0x0000
    START_REALTIME = 0x0002
    START_BUFFERED = 0x0003
    START_MULTI_UNIT = 0x0004
    RESET_LATCH = 0x0041
    SET_BIAS = 0x0042

    @property
    def starts_stream(self) -> bool:
        return self in (Command.START_REALTIME, Command.START_BUFFERED, Command.START_MULTI_UNIT)


class RdtDecodeError(ValueError):
    """A datagram that is not valid RDT; ``reason`` is one of the stable codes above."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True, slots=True)
class Calibration:
    """Counts per SI unit, from the box's calibration page (``cfgcpf``, ``cfgcpt``)."""

    counts_per_force: float = 1.0e6  # counts per N
    counts_per_torque: float = 1.0e6  # counts per N·m

    def __post_init__(self) -> None:
        for name in ("counts_per_force", "counts_per_torque"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"Calibration.{name} must be finite and > 0, got {v!r}")

    @property
    def scale(self) -> FloatArray:
        """SI per count for ``Fx Fy Fz Tx Ty Tz``."""
        f, t = 1.0 / self.counts_per_force, 1.0 / self.counts_per_torque
        return np.array([f, f, f, t, t, t])


@dataclass(frozen=True, slots=True)
class RdtRequest:
    command: Command
    sample_count: int = 0  # 0: stream until stopped


@dataclass(frozen=True, slots=True)
class RdtRecord:
    """One 36-byte record. ``counts``: ``Fx Fy Fz Tx Ty Tz`` as the box sent them."""

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: Counts

    def wrench(self, cal: Calibration) -> FloatArray:
        """The record in SI (N, N·m)."""
        return np.array(self.counts, dtype=np.float64) * cal.scale


def build_request(command: Command | int, sample_count: int = 0) -> bytes:
    """The 8-byte request. Raises ValueError for an unknown command or a count out of uint32."""
    cmd = Command(command)
    if not 0 <= sample_count < _U32:
        raise ValueError(f"sample_count must be in [0, 2**32), got {sample_count}")
    return _REQUEST.pack(HEADER, int(cmd), sample_count)


def decode_request(data: bytes) -> RdtRequest:
    """Box side: the client's request."""
    if not data:
        raise RdtDecodeError("empty", "zero-length request")
    if len(data) != REQUEST_SIZE:
        raise RdtDecodeError("length", f"request of {len(data)} bytes, expected 8")
    header, command, count = _REQUEST.unpack(data)
    if header != HEADER:
        raise RdtDecodeError("header", f"header 0x{header:04x}, expected 0x1234")
    try:
        cmd = Command(command)
    except ValueError:
        raise RdtDecodeError("command", f"unknown command 0x{command:04x}") from None
    return RdtRequest(cmd, count)


def encode_record(record: RdtRecord) -> bytes:
    """Box side: one record. Raises ValueError (struct.error) for values out of range."""
    try:
        return _RECORD.pack(record.rdt_sequence, record.ft_sequence, record.status, *record.counts)
    except struct.error as exc:
        raise ValueError(f"record out of range: {exc}") from exc


def encode_records(records: list[RdtRecord]) -> bytes:
    """Box side: a buffered datagram (records back to back)."""
    return b"".join(encode_record(r) for r in records)


def decode_records(data: bytes) -> list[RdtRecord]:
    """Client side: every record of a (real-time or buffered) datagram, in wire order."""
    n = len(data)
    if n == 0:
        raise RdtDecodeError("empty", "zero-length datagram")
    if n % RECORD_SIZE:
        raise RdtDecodeError("length", f"{n} bytes is not a multiple of {RECORD_SIZE}")
    if n > MAX_RECORDS * RECORD_SIZE:
        raise RdtDecodeError("oversized", f"{n // RECORD_SIZE} records > {MAX_RECORDS}")
    return [
        RdtRecord(rdt, ft, status, (fx, fy, fz, tx, ty, tz))
        for rdt, ft, status, fx, fy, fz, tx, ty, tz in _RECORD.iter_unpack(data)
    ]
