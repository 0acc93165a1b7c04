"""MCAP recordings of the control loop: the ``Recorder`` (``recorder``) and the reader back
into numpy tables.

The loop's side packs each cycle into a compact binary record (``cycle_codec``: ROS 1 bytes,
about 0.4 kB) and writes it into a pipe without blocking; a writer process
(``recording_process``) frames the records into MCAP, compresses and writes them. A full pipe
(1 MiB where the system allows, about 9 s of cycles at 250 Hz) drops the record and counts it
(``Recorder.drops``): the loop never waits for the disk, the compressor or the writer. The
writer finishes each chunk within ``flush_s`` (0.5 s), so a writer killed outright loses less
than that; when only the daemon dies (SIGKILL included) the writer sees the pipe close and
completes the file. Recordings can be split into complete segments (``Recorder.rotate()``,
``rotate_bytes``, ``rotate_s``; ``recording_segments`` lists them).

Cycles are ROS 1 messages with a ros1msg schema; events and /meta are JSON with a JSON schema:
the ``mcap`` CLI, Foxglove and the rosbags library read the files without forceplan. The
reader also reads the JSON cycle records of older recordings (non-finite floats were written
as null there and read back as NaN), and a file cut short by a crash (`analysis/reading.py`)
up to its first damaged record.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from numpy.typing import NDArray

from forceplan.service.analysis.recorder import Recorder
from forceplan.service.analysis.recording_writer import segment_path
from forceplan.service.analysis.records import (
    VECTOR_FIELDS,
    CycleRecord,
    Event,
    cycle_topic,
)

__all__ = [
    "VECTOR_FIELDS",
    "CycleRecord",
    "CycleTable",
    "Event",
    "Recorder",
    "Recording",
    "cycle_topic",
    "read_recording",
    "recording_segments",
]

FloatArray = NDArray[np.float64]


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


def recording_segments(first: Path) -> list[Path]:
    """The files of a recording that starts at ``first``, in order (``first`` itself, then
    ``<stem>-001<suffix>``, ...), as far as they exist."""
    out: list[Path] = []
    while (path := segment_path(Path(first), len(out))).exists():
        out.append(path)
    return out


def iter_topics(path: Path) -> Iterable[str]:
    """The topics (channels) present in a recording."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    if summary is None:
        return []
    return sorted(str(c.topic) for c in summary.channels.values())
