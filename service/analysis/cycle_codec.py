"""Binary encoding of the per-cycle records: ROS 1 serialisation with a declared ros1msg schema.

ROS 1 encoding is a plain little-endian layout (fixed arrays without a length, strings and
variable arrays with a uint32 length first), so packing a record is one ``struct`` call plus
two cached strings, and any MCAP viewer that knows ROS 1 (Foxglove, the ``mcap`` CLI, the
rosbags library) decodes it from the schema text in the file alone, without ROS installed.
NaN and infinities are plain IEEE doubles here (the old JSON recordings wrote them as null).
"""

from __future__ import annotations

import struct
from typing import Any, Final

from forceplan.service.analysis.records import VECTOR_FIELDS, CycleRecord

__all__ = [
    "CYCLE_MESSAGE_ENCODING",
    "CYCLE_SCHEMA_ENCODING",
    "CYCLE_SCHEMA_NAME",
    "CYCLE_SCHEMA_TEXT",
    "CycleEncoder",
    "decode_cycle",
    "peek_time_and_arm",
]

CYCLE_SCHEMA_NAME: Final = "forceplan/Cycle"
CYCLE_SCHEMA_ENCODING: Final = "ros1msg"
CYCLE_MESSAGE_ENCODING: Final = "ros1"
CYCLE_SCHEMA_TEXT: Final = """\
# One control step of one arm (forceplan). SI units; positions are the TCP in the world frame.
float64 t               # robot time [s]
float64[6] q            # measured joints [rad]
float64[6] q_d          # commanded joints [rad]
float64[3] x            # measured TCP position [m]
float64[3] x_0          # nominal trajectory [m]
float64[3] x_d          # commanded reference x_0 + x_f [m]
float64[3] f            # processed force in the task frame [N]
float64[3] f_d          # desired force in the task frame [N]
float64[3] e_f          # f_d - f [N]
float64[3] x_f          # force correction [m]
bool outer              # the outer (force/motion) law ran this step
float64 latency_s       # feedback received to command sent, wall clock [s]
string arm
string state            # supervisor state
string[] extra_names    # optional named scalars: names...
float64[] extra_values  # ...and values
"""

_WIDTH: Final = sum(VECTOR_FIELDS.values())  # 33 doubles
_U32: Final = struct.Struct("<I")
_FIXED: Final = struct.Struct(f"<d{_WIDTH}d?d")  # t, the vectors, outer, latency_s
_NO_EXTRA: Final = b"\0" * 8  # two empty arrays
_CACHE_LIMIT: Final = 256  # distinct (arm, state) pairs / extra-name sets kept encoded


def _string(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


class CycleEncoder:
    """Encodes ``CycleRecord`` into ROS 1 bytes; keeps the few strings (arm and state, extra
    names) encoded. One per writer; not thread-safe."""

    def __init__(self) -> None:
        self._labels: dict[tuple[str, str], bytes] = {}
        self._names: dict[tuple[str, ...], tuple[bytes, struct.Struct]] = {}

    def _label(self, arm: str, state: str) -> bytes:
        key = (arm, state)
        out = self._labels.get(key)
        if out is None:
            out = _string(arm) + _string(state)
            if len(self._labels) < _CACHE_LIMIT:
                self._labels[key] = out
        return out

    def _extra(self, extra: dict[str, float]) -> bytes:
        if not extra:
            return _NO_EXTRA
        keys = tuple(extra)
        cached = self._names.get(keys)
        if cached is None:
            names = _U32.pack(len(keys)) + b"".join(_string(k) for k in keys)
            cached = (names, struct.Struct(f"<I{len(keys)}d"))
            if len(self._names) < _CACHE_LIMIT:
                self._names[keys] = cached
        names, values = cached
        return names + values.pack(len(keys), *extra.values())

    def encode(self, rec: CycleRecord) -> bytes:
        """The record's bytes. Raises ValueError for vectors of the wrong width or values that
        are not numbers."""
        try:
            fixed = _FIXED.pack(
                rec.t,
                *rec.q,
                *rec.q_d,
                *rec.x,
                *rec.x_0,
                *rec.x_d,
                *rec.f,
                *rec.f_d,
                *rec.e_f,
                *rec.x_f,
                bool(rec.outer),
                rec.latency_s,
            )
            return fixed + self._label(rec.arm, rec.state) + self._extra(rec.extra)
        except struct.error as exc:
            for name, width in VECTOR_FIELDS.items():
                if len(getattr(rec, name)) != width:
                    raise ValueError(
                        f"cycle field {name!r} has {len(getattr(rec, name))} values"
                    ) from exc
            raise ValueError(f"cycle record of {rec.arm!r} at t={rec.t!r}: {exc}") from exc


def peek_time_and_arm(data: bytes) -> tuple[float, str]:
    """Robot time (s) and arm of an encoded record, without decoding the rest."""
    (t,) = struct.unpack_from("<d", data, 0)
    (n,) = _U32.unpack_from(data, _FIXED.size)
    return t, data[_FIXED.size + 4 : _FIXED.size + 4 + n].decode()


def _strings(data: bytes, pos: int, count: int) -> tuple[list[str], int]:
    out = []
    for _ in range(count):
        (n,) = _U32.unpack_from(data, pos)
        out.append(data[pos + 4 : pos + 4 + n].decode())
        pos += 4 + n
    return out, pos


def decode_cycle(data: bytes) -> dict[str, Any]:
    """An encoded record as a dict of the ``CycleRecord`` fields (vectors as lists).

    Raises ValueError for truncated or foreign bytes.
    """
    try:
        values = _FIXED.unpack_from(data, 0)
        (arm, state), pos = _strings(data, _FIXED.size, 2)
        (count,) = _U32.unpack_from(data, pos)
        names, pos = _strings(data, pos + 4, count)
        (count_v,) = _U32.unpack_from(data, pos)
        extra_values = struct.unpack_from(f"<{count_v}d", data, pos + 4)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"not a {CYCLE_SCHEMA_NAME} record: {exc}") from exc
    if count != count_v:
        raise ValueError(f"{CYCLE_SCHEMA_NAME}: {count} extra names but {count_v} values")
    out: dict[str, Any] = {"t": values[0], "arm": arm, "state": state}
    start = 1
    for name, width in VECTOR_FIELDS.items():
        out[name] = list(values[start : start + width])
        start += width
    out["outer"] = bool(values[start])
    out["latency_s"] = values[start + 1]
    out["extra"] = dict(zip(names, extra_values, strict=True))
    return out
