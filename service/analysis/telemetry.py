"""MCAP recorder for the control loop, and a reader back into numpy tables.

One JSON message per control step on ``/<arm>/cycle``, state transitions and other events on
``/events``, and one ``/meta`` message first (config text, rates, experiment name). Messages
use JSON encoding with a JSON schema, so the ``mcap`` CLI and Foxglove can read the file.
Non-finite floats are written as ``null`` (JSON has no NaN) and read back as NaN.

The recorder is not thread-safe: call it from the control loop only. ``close()`` writes the
summary and index; a file from a process killed before ``close()`` lacks them and loses at
most the last, unfinished chunk: ``read_recording`` streams it and keeps every record before.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Final, Self

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

__all__ = [
    "CycleRecord",
    "CycleTable",
    "Event",
    "Recorder",
    "Recording",
    "read_recording",
]

FloatArray = NDArray[np.float64]

META_TOPIC: Final = "/meta"
EVENTS_TOPIC: Final = "/events"
CYCLE_SCHEMA_NAME: Final = "forceplan.Cycle"
EVENT_SCHEMA_NAME: Final = "forceplan.Event"
META_SCHEMA_NAME: Final = "forceplan.Meta"
PROFILE: Final = "forceplan"


def cycle_topic(arm: str) -> str:
    """The channel (topic) of an arm's cycle records."""
    return f"/{arm}/cycle"


@dataclass(frozen=True, slots=True)
class CycleRecord:
    """One control step of one arm. SI units; positions are the TCP in the world frame."""

    t: float  # robot time, s
    arm: str
    state: str  # supervisor state name
    q: list[float]  # rad, measured joints (6)
    q_d: list[float]  # rad, commanded joints (6)
    x: list[float]  # m, measured TCP position (3)
    x_0: list[float]  # m, nominal trajectory (3)
    x_d: list[float]  # m, commanded reference x_0 + x_f (3)
    f: list[float]  # N, processed force in the task frame (3)
    f_d: list[float]  # N, desired force in the task frame (3)
    e_f: list[float]  # N, f_d − f (3)
    x_f: list[float]  # m, force correction (3)
    outer: bool  # True if the outer (force/motion) law ran this step
    latency_s: float  # s, feedback received → command sent (wall clock)
    extra: dict[str, float] = field(default_factory=dict)  # optional named scalars


#: Vector fields of a cycle and their nominal width (used for empty tables).
VECTOR_FIELDS: Final[dict[str, int]] = {
    "q": 6,
    "q_d": 6,
    "x": 3,
    "x_0": 3,
    "x_d": 3,
    "f": 3,
    "f_d": 3,
    "e_f": 3,
    "x_f": 3,
}

_UNITS: Final[dict[str, str]] = {
    "t": "s",
    "q": "rad",
    "q_d": "rad",
    "x": "m",
    "x_0": "m",
    "x_d": "m",
    "f": "N",
    "f_d": "N",
    "e_f": "N",
    "x_f": "m",
    "latency_s": "s",
}

_NUMBER: Final[dict[str, Any]] = {"type": ["number", "null"]}


def _cycle_schema() -> dict[str, Any]:
    props: dict[str, Any] = {
        "t": {**_NUMBER, "description": "robot time [s]"},
        "arm": {"type": "string"},
        "state": {"type": "string", "description": "supervisor state"},
    }
    for name, width in VECTOR_FIELDS.items():
        props[name] = {
            "type": "array",
            "items": _NUMBER,
            "minItems": width,
            "maxItems": width,
            "description": f"[{_UNITS[name]}]",
        }
    props["outer"] = {"type": "boolean", "description": "outer law ran this step"}
    props["latency_s"] = {**_NUMBER, "description": "feedback to command, wall [s]"}
    props["extra"] = {"type": "object", "additionalProperties": _NUMBER}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": CYCLE_SCHEMA_NAME,
        "type": "object",
        "properties": props,
        "required": [f.name for f in fields(CycleRecord)],
    }


_EVENT_SCHEMA: Final[dict[str, Any]] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": EVENT_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "t": {**_NUMBER, "description": "robot time [s]"},
        "arm": {"type": "string"},
        "kind": {"type": "string"},
        "detail": {"type": "string"},
    },
    "required": ["t", "arm", "kind", "detail"],
}

_META_SCHEMA: Final[dict[str, Any]] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": META_SCHEMA_NAME,
    "type": "object",
}


def _to_ns(t: float) -> int:
    """Robot time (s) → MCAP log time (ns, unsigned); negative or non-finite → 0."""
    if not t > 0.0 or math.isinf(t):
        return 0
    return round(t * 1e9)


def _json_default(obj: object) -> Any:
    """Let numpy values through ``json.dumps`` (only called for unknown types)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite_or_none(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite_or_none(obj.tolist())
    if isinstance(obj, np.floating):
        return _finite_or_none(float(obj))
    return obj


def _dumps(obj: dict[str, Any]) -> bytes:
    """Compact JSON; NaN/±inf become null (checked cheaply on the encoded text)."""
    s = json.dumps(obj, separators=(",", ":"), default=_json_default)
    if "NaN" in s or "Infinity" in s:  # rare: re-encode strictly
        s = json.dumps(
            _finite_or_none(obj), separators=(",", ":"), default=_json_default, allow_nan=False
        )
    return s.encode()


class Recorder:
    """Writes a forceplan MCAP recording. A context manager; ``close()`` is idempotent.

    ``meta`` must be JSON-serialisable (numpy values and paths are converted). The report
    reads ``experiment`` (str) and ``outer_rate_hz`` (float) from it. Small chunks (64 KiB,
    about 0.8 s at 250 Hz) keep the occasional chunk-compression stall under ~1 ms.
    """

    def __init__(
        self,
        path: Path,
        *,
        meta: dict[str, Any],
        chunk_size: int = 64 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
    ) -> None:
        self._path = Path(path)
        self._stream: IO[bytes] = open(self._path, "wb")  # noqa: SIM115 - closed in close()
        try:
            self._writer = Writer(self._stream, chunk_size=chunk_size, compression=compression)
            self._writer.start(profile=PROFILE, library="forceplan")
            self._cycle_schema = self._register_schema(CYCLE_SCHEMA_NAME, _cycle_schema())
            event_schema = self._register_schema(EVENT_SCHEMA_NAME, _EVENT_SCHEMA)
            meta_schema = self._register_schema(META_SCHEMA_NAME, _META_SCHEMA)
            self._events_channel = self._register_channel(EVENTS_TOPIC, event_schema)
            meta_channel = self._register_channel(META_TOPIC, meta_schema)
            self._writer.add_message(meta_channel, log_time=0, data=_dumps(meta), publish_time=0)
        except BaseException:
            self._stream.close()
            raise
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._closed = False
        self._cycles_written = 0

    def _register_schema(self, name: str, schema: dict[str, Any]) -> int:
        data = json.dumps(schema).encode()
        return int(self._writer.register_schema(name=name, encoding="jsonschema", data=data))

    def _register_channel(self, topic: str, schema_id: int) -> int:
        return int(
            self._writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
        )

    @property
    def path(self) -> Path:
        """The file being written."""
        return self._path

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def cycles_written(self) -> int:
        """Number of cycle records written so far (all arms)."""
        return self._cycles_written

    def _add(self, channel: int, t: float, data: bytes) -> None:
        if self._closed:
            raise RuntimeError(f"recorder for {self._path} is closed")
        seq = self._seq.get(channel, 0)
        self._seq[channel] = seq + 1
        ns = _to_ns(t)
        self._writer.add_message(channel, log_time=ns, data=data, publish_time=ns, sequence=seq)

    def write_cycle(self, rec: CycleRecord) -> None:
        """Record one control step on ``/<arm>/cycle`` (log time = robot time)."""
        channel = self._channels.get(rec.arm)
        if channel is None:
            if self._closed:
                raise RuntimeError(f"recorder for {self._path} is closed")
            channel = self._register_channel(cycle_topic(rec.arm), self._cycle_schema)
            self._channels[rec.arm] = channel
        data = _dumps(
            {
                "t": rec.t,
                "arm": rec.arm,
                "state": rec.state,
                "q": rec.q,
                "q_d": rec.q_d,
                "x": rec.x,
                "x_0": rec.x_0,
                "x_d": rec.x_d,
                "f": rec.f,
                "f_d": rec.f_d,
                "e_f": rec.e_f,
                "x_f": rec.x_f,
                "outer": rec.outer,
                "latency_s": rec.latency_s,
                "extra": rec.extra,
            }
        )
        self._add(channel, rec.t, data)
        self._cycles_written += 1

    def write_event(self, t: float, arm: str, kind: str, detail: str) -> None:
        """Record an event (state transition, fault, …) on ``/events``."""
        data = _dumps({"t": t, "arm": arm, "kind": kind, "detail": detail})
        self._add(self._events_channel, t, data)

    def close(self) -> None:
        """Finish the file (summary, indexes) and close it. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        finish: Callable[[], None] = self._writer.finish  # untyped in mcap
        try:
            finish()
        finally:
            self._stream.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@dataclass(frozen=True, slots=True)
class Event:
    """A recorded event."""

    t: float
    arm: str
    kind: str
    detail: str


@dataclass(frozen=True, eq=False)
class CycleTable:
    """One arm's cycles as numpy arrays, one row per step (shapes in brackets)."""

    arm: str
    t: FloatArray  # (N,)
    state: NDArray[np.str_]  # (N,)
    q: FloatArray  # (N, 6)
    q_d: FloatArray  # (N, 6)
    x: FloatArray  # (N, 3)
    x_0: FloatArray  # (N, 3)
    x_d: FloatArray  # (N, 3)
    f: FloatArray  # (N, 3)
    f_d: FloatArray  # (N, 3)
    e_f: FloatArray  # (N, 3)
    x_f: FloatArray  # (N, 3)
    outer: NDArray[np.bool_]  # (N,)
    latency_s: FloatArray  # (N,)
    extra: dict[str, FloatArray] = field(default_factory=dict)  # (N,) each; NaN where absent

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def select(self, mask: NDArray[np.bool_]) -> CycleTable:
        """The rows where ``mask`` is True."""
        kw: dict[str, Any] = {
            f.name: getattr(self, f.name)[mask]
            for f in fields(self)
            if f.name not in ("arm", "extra")
        }
        return CycleTable(arm=self.arm, extra={k: v[mask] for k, v in self.extra.items()}, **kw)

    @classmethod
    def from_records(cls, records: Sequence[CycleRecord], *, arm: str | None = None) -> CycleTable:
        """Build a table from records (all of one arm)."""
        name = arm if arm is not None else (records[0].arm if records else "")
        return _build_table(name, records, getattr)


def _build_table(arm: str, rows: Sequence[Any], get: Callable[[Any, str], Any]) -> CycleTable:
    n = len(rows)
    vec: dict[str, FloatArray] = {}
    for name, width in VECTOR_FIELDS.items():
        if n == 0:
            vec[name] = np.zeros((0, width))
            continue
        try:
            arr = np.array([get(r, name) for r in rows], dtype=np.float64)
        except ValueError as exc:
            raise ValueError(f"arm {arm!r}: field {name!r} has rows of different lengths") from exc
        vec[name] = arr.reshape(n, -1)
    extras: list[dict[str, float]] = [get(r, "extra") or {} for r in rows]
    keys: dict[str, None] = {}
    for e in extras:
        keys.update(dict.fromkeys(e))
    extra = {k: np.array([e.get(k) for e in extras], dtype=np.float64) for k in keys}
    return CycleTable(
        arm=arm,
        t=np.array([get(r, "t") for r in rows], dtype=np.float64).reshape(n),
        state=np.array([get(r, "state") for r in rows], dtype=np.str_).reshape(n),
        outer=np.array([get(r, "outer") for r in rows], dtype=np.bool_).reshape(n),
        latency_s=np.array([get(r, "latency_s") for r in rows], dtype=np.float64).reshape(n),
        extra=extra,
        **vec,
    )


@dataclass(frozen=True)
class Recording:
    """A recording read back: the /meta dict, per-arm cycle tables, events in time order."""

    meta: dict[str, Any]
    cycles: dict[str, CycleTable]
    events: list[Event]
    complete: bool  # the file had its summary (closed cleanly)
    damage: str | None = None  # where and why reading stopped early (a crash cut the file)


def _dict_get(row: Any, name: str) -> Any:
    return row.get(name)


def build_table(arm: str, rows: Sequence[dict[str, Any]]) -> CycleTable:
    """A table from decoded cycle messages (JSON maps) of one arm."""
    return _build_table(arm, rows, _dict_get)


def read_recording(path: Path) -> Recording:
    """Read a forceplan MCAP file, also one cut short by a crash (`analysis/reading.py`)."""
    from forceplan.service.analysis.reading import read_recording as read

    return read(path)


def iter_topics(path: Path) -> Iterable[str]:
    """The topics (channels) present in a recording."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    if summary is None:
        return []
    return sorted(str(c.topic) for c in summary.channels.values())
