"""One look for every forceplan figure: colours, line styles, phase shading, event marks.

Desired signals are dashed and drawn over the measured ones (a higher z-order), in a colour
far from the measured one; the supervisor's phases are shaded and named along the top; events
(contact, operator commands, faults) are vertical marks with a short label.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from forceplan.service.analysis.coverage import OPERATOR_PREFIX, Phase
from forceplan.service.analysis.telemetry import Event

DPI = 120
MEASURED: dict[str, Any] = {"color": "#1f5fa8", "linewidth": 1.3, "label": "measured", "zorder": 2}
DESIRED: dict[str, Any] = {
    "color": "#e8710a",
    "linewidth": 1.6,
    "linestyle": (0, (5, 3)),
    "label": "desired",
    "zorder": 3,
}
ERROR: dict[str, Any] = {"color": "black", "linewidth": 1.0, "zorder": 3}
COMPONENTS = ("#1b9e77", "#7570b3", "#d95f02")
PHASE_COLOURS = {
    "approach": "#e8e8e8",
    "contact": "#fff2b3",
    "track": "#dff2dc",
    "retract": "#dbe8f7",
    "fault": "#f7d4d4",
}
# A phase name's width per character, as a fraction of the time axis (8 pt on an 8 in figure).
NAME_CHAR_WIDTH = 0.009
# Events closer than this fraction of the time axis share one mark and one label.
MARK_GAP = 0.015
EVENT_COLOURS = {"contact": "#555555", "operator": "#8e24aa", "fault": "#c62828"}


@dataclass(frozen=True)
class Mark:
    """An event drawn as a vertical line: time [s] on the plot's axis, label, kind of mark."""

    t: float
    label: str
    kind: str  # contact | operator | fault


def marks(events: Sequence[Event], t_origin: float) -> list[Mark]:
    """The events worth a mark: contact, every operator command, every fault, and robot
    sessions lost or started after the first."""
    out: list[Mark] = []
    sessions = 0
    for e in events:
        t = e.t - t_origin
        if e.kind == "approach->contact":
            out.append(Mark(t, "contact", "contact"))
        elif e.kind.startswith(OPERATOR_PREFIX):
            name = e.kind.removeprefix(OPERATOR_PREFIX).replace("_", "-")
            detail = "" if e.detail == "accepted" else e.detail
            out.append(Mark(t, f"{name} {detail}".strip(), "operator"))
        elif e.kind.endswith("->fault"):
            out.append(Mark(t, "fault", "fault"))
        elif e.kind == "link:session_lost":
            out.append(Mark(t, "session lost", "fault"))
        elif e.kind == "link:session_started":
            sessions += 1
            if sessions > 1:
                out.append(Mark(t, "new session", "fault"))
    return out


def new_figure(rows: int = 1, *, height: float | None = None) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(8.0, height or 2.6 + 2.2 * rows), layout="constrained")
    axes = fig.subplots(rows, 1, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3, linewidth=0.6)
        ax.tick_params(labelsize=9)
    return fig, list(axes)


def shade_phases(ax: Axes, phases: Sequence[Phase], t_origin: float, *, names: bool) -> None:
    """Shade each phase behind the curves; with `names`, write its name along the top (names
    of short phases that would overlap go one line higher)."""
    shaded = [p for p in phases if p.state in PHASE_COLOURS]
    for phase in shaded:
        ax.axvspan(
            phase.t0 - t_origin,
            phase.t1 - t_origin,
            color=PHASE_COLOURS[phase.state],
            zorder=0,
            linewidth=0,
        )
    if not names or not shaded:
        return
    span = max(p.t1 for p in phases) - min(p.t0 for p in phases) or 1.0
    right_edge = [-np.inf, -np.inf]  # per text line, where the last name ends (data units)
    for phase in shaded:
        centre = (phase.t0 + phase.t1) / 2 - t_origin
        half = 0.5 * len(phase.state) * NAME_CHAR_WIDTH * span
        line = 0 if centre - half > right_edge[0] else 1
        right_edge[line] = centre + half
        ax.text(
            centre,
            1.01 + 0.06 * line,
            phase.state,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=8,
            color="#444444",
            clip_on=False,
        )


def _grouped(items: Sequence[Mark], gap: float) -> list[Mark]:
    """Marks closer than `gap` drawn as one, labels joined, in the most severe colour."""
    severity = {"contact": 0, "operator": 1, "fault": 2}
    groups: list[list[Mark]] = []
    for mark in sorted(items, key=lambda m: m.t):
        if groups and mark.t - groups[-1][0].t < gap:
            groups[-1].append(mark)
        else:
            groups.append([mark])
    return [
        Mark(
            group[0].t,
            ", ".join(dict.fromkeys(m.label for m in group)),
            max((m.kind for m in group), key=severity.__getitem__),
        )
        for group in groups
    ]


def draw_marks(ax: Axes, items: Sequence[Mark], *, labels: bool) -> None:
    """Vertical lines at the events (call after plotting: uses the axis' time span)."""
    lo, hi = ax.get_xlim()
    for mark in _grouped(items, MARK_GAP * (hi - lo)):
        colour = EVENT_COLOURS[mark.kind]
        ax.axvline(mark.t, color=colour, linewidth=0.9, linestyle=":", zorder=4)
        if labels:
            ax.text(
                mark.t,
                0.98,
                f" {mark.label}",
                transform=ax.get_xaxis_transform(),
                rotation=90,
                ha="left",
                va="top",
                fontsize=7.5,
                color=colour,
                zorder=5,
            )


def save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path
