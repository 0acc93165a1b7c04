"""What a report's indexes cover, and why they may not compare with the paper's row.

From one arm's cycles and the recorded events: the phases in robot time, the scored window,
whether the task ran to its end, the operator's interventions (events ``operator:<command>``
recorded by the daemon: pause, resume, set-force, load), faults, and a recording cut short.
Each reason a run is not the paper's experiment becomes a caveat printed above the comparison.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forceplan.service.analysis.telemetry import CycleTable, Event, Recording

__all__ = ["OPERATOR_PREFIX", "Coverage", "Phase", "coverage", "phases"]

OPERATOR_PREFIX = "operator:"
LINK_PREFIX = "link:"
TRACK = "track"
# Operator commands that change a run while it is scored (a start or status does not).
ALTERING = frozenset({"pause", "resume", "set_force", "set-force", "tare", "stop"})
# The tracked time may fall short of the task's duration by a few outer steps.
DURATION_SLACK_S = 0.2


@dataclass(frozen=True)
class Phase:
    """One stretch of a supervisor state, robot time [s] of its first and last cycle."""

    state: str
    t0: float
    t1: float


@dataclass(frozen=True)
class Coverage:
    recording_complete: bool
    damage: str | None
    phases: list[Phase]
    window: tuple[float, float] | None  # robot time [s] the indexes are computed over
    tracked_s: float
    task_duration_s: float | None
    task_finished: bool
    operator_events: list[Event]
    faults: list[Event]
    samples: int
    restarts: list[Event] = field(default_factory=list)  # robot sessions after the first
    caveats: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """The paper's experiment as it is meant to run: whole, untouched, closed cleanly."""
        return not self.caveats

    def summary(self) -> str:
        """One line: what the indexes cover."""
        if self.window is None:
            return "covers: no track samples"
        t0, t1 = self.window
        of = "" if self.task_duration_s is None else f" of the task's {self.task_duration_s:g} s"
        events = ", ".join(_event_text(e) for e in self.operator_events) or "none"
        return (
            f"covers: phase {TRACK}, robot time {t0:.2f}–{t1:.2f} s ({self.tracked_s:.1f} s{of},"
            f" {self.samples} cycles); recording "
            f"{'complete' if self.recording_complete else 'cut short'}; operator events: {events}"
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "complete": self.complete,
            "recording_complete": self.recording_complete,
            "damage": self.damage,
            "phases": [{"state": p.state, "t0": p.t0, "t1": p.t1} for p in self.phases],
            "window": None if self.window is None else list(self.window),
            "tracked_s": self.tracked_s,
            "task_duration_s": self.task_duration_s,
            "task_finished": self.task_finished,
            "samples": self.samples,
            "operator_events": [_event_json(e) for e in self.operator_events],
            "faults": [_event_json(e) for e in self.faults],
            "session_restarts": [_event_json(e) for e in self.restarts],
            "caveats": list(self.caveats),
        }


def _event_json(e: Event) -> dict[str, Any]:
    return {"t": e.t, "arm": e.arm, "kind": e.kind, "detail": e.detail}


def _event_text(e: Event) -> str:
    name = e.kind.removeprefix(OPERATOR_PREFIX).replace("_", "-")
    detail = f" {e.detail}" if e.detail and e.detail != "accepted" else ""
    return f"{name}{detail} at {e.t:.1f} s"


def phases(table: CycleTable) -> list[Phase]:
    """Contiguous runs of the same state, in time order."""
    if len(table) == 0:
        return []
    state = table.state
    starts = np.flatnonzero(np.r_[True, state[1:] != state[:-1]])
    ends = np.r_[starts[1:] - 1, len(table) - 1]
    return [
        Phase(str(state[a]), float(table.t[a]), float(table.t[b]))
        for a, b in zip(starts, ends, strict=True)
    ]


def _task_duration(meta: dict[str, Any]) -> float | None:
    text = meta.get("config_text")
    if not isinstance(text, str):
        return None
    try:
        duration = tomllib.loads(text).get("task", {}).get("duration")
    except tomllib.TOMLDecodeError:
        return None
    return float(duration) if isinstance(duration, int | float) else None


def coverage(
    rec: Recording, arm: str, window: tuple[float, float] | None, samples: int
) -> Coverage:
    """What the indexes over `window` (the track samples) of `arm` stand for."""
    table = rec.cycles[arm]
    runs = phases(table)
    tracks = [p for p in runs if p.state == TRACK]
    tracked = sum(p.t1 - p.t0 for p in tracks)
    ours = [e for e in rec.events if e.arm in (arm, "", "*", "cell")]
    operator = [e for e in ours if e.kind.startswith(OPERATOR_PREFIX)]
    # A fault after the task was done (the robot gone at the end) does not touch the run.
    done = next((e.t for e in ours if e.kind.endswith("->done")), math.inf)
    faults = [e for e in ours if e.kind.endswith("->fault") and e.t <= done]
    sessions = [e for e in ours if e.kind == f"{LINK_PREFIX}session_started"]
    finished = any(e.kind == "track->retract" and e.detail == "task finished" for e in ours)
    duration = _task_duration(rec.meta)
    if window is None and tracks:
        window = (tracks[0].t0, tracks[-1].t1)
    result = Coverage(
        recording_complete=rec.complete,
        damage=rec.damage,
        phases=runs,
        window=window,
        tracked_s=tracked,
        task_duration_s=duration,
        task_finished=finished,
        operator_events=operator,
        faults=faults,
        samples=samples,
        restarts=sessions[1:],
    )
    result.caveats.extend(_caveats(result, len(tracks)))
    return result


def _caveats(c: Coverage, track_runs: int) -> list[str]:
    out: list[str] = []
    if not c.recording_complete:
        why = f" ({c.damage})" if c.damage else ""
        out.append(f"the recording was not closed (the daemon crashed or still runs){why}")
    if not c.task_finished:
        of = "" if c.task_duration_s is None else f" of {c.task_duration_s:g} s"
        out.append(f"the task did not run to its end: {c.tracked_s:.1f} s{of} tracked")
    elif c.task_duration_s is not None and c.tracked_s < c.task_duration_s - DURATION_SLACK_S:
        out.append(f"only {c.tracked_s:.1f} s of the task's {c.task_duration_s:g} s were tracked")
    if track_runs > 1:
        out.append(f"the task was tracked in {track_runs} separate stretches")
    changed = [e for e in c.operator_events if _alters(e, c.window)]
    if changed:
        out.append("the operator changed the run: " + ", ".join(_event_text(e) for e in changed))
    if c.restarts:
        out.append(
            "the robot's session restarted: " + ", ".join(f"at {e.t:.1f} s" for e in c.restarts)
        )
    for fault in c.faults:
        out.append(f"fault at {fault.t:.1f} s: {fault.detail}")
    return out


def _alters(e: Event, window: tuple[float, float] | None) -> bool:
    """A task loaded over the wire is not the file's; other commands matter while scored."""
    name = e.kind.removeprefix(OPERATOR_PREFIX)
    if name in ("load_task", "load-task"):
        return True
    inside = window is None or window[0] <= e.t <= window[1]
    return name in ALTERING and inside
