"""Sans-I/O Net F/T box (the sensor side of RDT), for the simulator and tests.

:class:`RdtBox` takes the clients' requests (:meth:`receive_request`) and turns each internal
sample (:meth:`sample`, SI) into the datagrams to send, with the address to send them to (the
source address of the start request, as a real box does). Bad requests are counted in
``drops`` by reason and ignored; nothing raises into the caller.

Behaviour chosen where the public facts are silent (``/work/shared/NETFT.md``):

- ``ft_sequence`` counts every internal sample, streamed or not; ``rdt_sequence`` counts the
  records of the current stream and starts at 1 with every start request (also in buffered
  mode, where ``records_per_packet`` records share one datagram);
- a stop request from any address stops the stream; a new start moves it to its sender;
- the software bias (0x0042) stores the current raw counts and subtracts them from later
  samples; reset-latch (0x0041) clears the latched status bits;
- counts beyond int32 are clipped and the record's status gets :data:`STATUS_SATURATED`
  (latched until a reset-latch request). The bit values are this sim's choice.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike

from forceplan.adapters.netft.codec import (
    I32_MAX,
    I32_MIN,
    Calibration,
    Command,
    FloatArray,
    RdtDecodeError,
    RdtRecord,
    decode_request,
    encode_records,
)

__all__ = ["STATUS_SATURATED", "BoxSample", "RdtBox"]

Address = tuple[Any, ...]

STATUS_SATURATED: Final = 0x0002_0000
_U32: Final = 2**32


@dataclass(frozen=True, slots=True)
class BoxSample:
    """What the box encoded for one internal sample: the SI value before rounding (after
    the box's bias) and the record (sent or not)."""

    wrench: FloatArray
    record: RdtRecord


class RdtBox:
    def __init__(self, calibration: Calibration, *, records_per_packet: int = 1) -> None:
        if records_per_packet < 1:
            raise ValueError(f"records_per_packet must be >= 1, got {records_per_packet}")
        self.calibration = calibration
        self._scale = calibration.scale
        self.records_per_packet = records_per_packet
        self.drops: Counter[str] = Counter()
        self.requests: Counter[str] = Counter()
        self.peer: Address | None = None
        self.mode: Command | None = None
        self.remaining: int | None = None  # records left for a sample_count request
        self.rdt_sequence = 0
        self.ft_sequence = 0
        self.latched = 0
        self._per_si = 1.0 / calibration.scale  # counts per SI unit
        self._bias = np.zeros(6)  # counts (integers in floats: exact below 2**53)
        self._raw = np.zeros(6)  # the last sample's unbiased counts
        self._last: RdtRecord | None = None
        self._last_exact = np.zeros(6)
        self._pending: list[RdtRecord] = []

    @property
    def streaming(self) -> bool:
        return self.peer is not None

    def receive_request(self, data: bytes, addr: Address) -> Command | None:
        """Handle one request datagram; returns its command (None: dropped)."""
        try:
            req = decode_request(data)
        except RdtDecodeError as exc:
            self.drops[exc.reason] += 1
            return None
        cmd = req.command
        self.requests[cmd.name.lower()] += 1
        if cmd.starts_stream:
            self.peer, self.mode = addr, cmd
            self.remaining = req.sample_count or None
            self.rdt_sequence = 0
            self._pending = []
        elif cmd is Command.STOP:
            self.peer = self.mode = self.remaining = None
            self._pending = []
        elif cmd is Command.SET_BIAS:
            self._bias = self._raw.copy()
        else:  # RESET_LATCH
            self.latched = 0
        return cmd

    def sample(
        self, wrench: ArrayLike, status: int = 0, *, frozen: bool = False
    ) -> tuple[BoxSample, list[tuple[bytes, Address]]]:
        """One internal sample (SI, sensor frame); see :meth:`sample_block`."""
        samples, out = self.sample_block(np.reshape(wrench, (1, 6)), [status], [frozen])
        return samples[0], out

    def sample_block(
        self,
        wrenches: ArrayLike,
        status: Sequence[int] | None = None,
        frozen: Sequence[bool] | None = None,
    ) -> tuple[list[BoxSample], list[tuple[bytes, Address]]]:
        """``n`` internal samples, oldest first: an (n, 6) array, SI, sensor frame, with
        each one's status bits and ``frozen`` flag (the box's sampling is stuck: the record
        repeats the previous ``ft_sequence`` and values). Returns what was encoded and the
        datagrams to send now. Raises ValueError for a bad shape or non-finite values."""
        w = np.asarray(wrenches, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 6 or not np.isfinite(w).all():
            raise ValueError(f"wrenches must be finite (n, 6) values, got {w!r}")
        raw = np.rint(w * self._per_si)
        biased = raw - self._bias
        clipped = np.minimum(np.maximum(biased, I32_MIN), I32_MAX)
        saturated = (clipped != biased).any(axis=1).tolist()
        counts_rows = clipped.astype(np.int64).tolist()
        exact_rows = w - self._bias * self._scale
        samples: list[BoxSample] = []
        out: list[tuple[bytes, Address]] = []
        for i, row in enumerate(counts_rows):
            st = status[i] if status else 0
            if frozen and frozen[i] and self._last is not None:
                counts, st, exact = self._last.counts, self._last.status | st, self._last_exact
            else:
                self.ft_sequence = (self.ft_sequence + 1) % _U32
                counts, exact = (row[0], row[1], row[2], row[3], row[4], row[5]), exact_rows[i]
                if saturated[i]:
                    self.latched |= STATUS_SATURATED
                st |= self.latched
            if self.peer is not None:
                self.rdt_sequence = self.rdt_sequence % _U32 + 1
                rec = RdtRecord(self.rdt_sequence, self.ft_sequence, st, counts)
                self._queue(rec, out)
            else:
                rec = RdtRecord(0, self.ft_sequence, st, counts)
            self._last, self._last_exact = rec, exact
            samples.append(BoxSample(exact, rec))
        if len(raw):
            self._raw = raw[-1]
        return samples, out

    def _queue(self, rec: RdtRecord, out: list[tuple[bytes, Address]]) -> None:
        peer = self.peer
        assert peer is not None
        self._pending.append(rec)
        last = False
        if self.remaining is not None:
            self.remaining -= 1
            last = self.remaining <= 0
        per_packet = self.records_per_packet if self.mode is Command.START_BUFFERED else 1
        if last or len(self._pending) >= per_packet:
            out.append((encode_records(self._pending), peer))
            self._pending = []
        if last:
            self.peer = self.mode = self.remaining = None
