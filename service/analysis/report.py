"""Post-run report: indexes, metrics.json and plots from a recording (``forceplan report``).

Reads from the ``/meta`` message: ``experiment`` (str, required), ``outer_rate_hz`` (float),
optionally ``metrics_window`` ([t0, t1] s, robot time) and ``arm`` (which arm to score).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from forceplan.service.analysis.metrics import (
    PAPER_TABLE1,
    Index,
    comparison_table,
    exp1_indexes,
    metrics_json,
)
from forceplan.service.analysis.plots import plot_exp1
from forceplan.service.analysis.telemetry import read_recording

__all__ = ["ReportResult", "print_report", "report"]


@dataclass(frozen=True)
class ReportResult:
    """What :func:`report` computed and wrote."""

    experiment: str
    arm: str | None
    outer_rate_hz: float | None
    indexes: list[Index]
    paper: list[Index]
    metrics_path: Path
    plots: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _window(meta: dict[str, Any]) -> tuple[float, float] | None:
    w = meta.get("metrics_window")
    if w is None:
        return None
    if not isinstance(w, list | tuple) or len(w) != 2:
        raise ValueError(f"meta metrics_window must be [t0, t1], got {w!r}")
    return float(w[0]), float(w[1])


def report(mcap_path: Path, out_dir: Path | None = None) -> ReportResult:
    """Recompute the indexes of a recording; write metrics.json and plots to ``out_dir``.

    ``out_dir`` defaults to the recording's folder. Raises ``ValueError`` if the recording
    has no experiment name or no cycles to score.
    """
    mcap_path = Path(mcap_path)
    out = mcap_path.parent if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = read_recording(mcap_path)
    experiment = rec.meta.get("experiment")
    if not isinstance(experiment, str) or not experiment:
        raise ValueError(f"{mcap_path}: /meta has no 'experiment' name")
    rate_raw = rec.meta.get("outer_rate_hz")
    rate = float(rate_raw) if isinstance(rate_raw, int | float) else None
    notes: list[str] = []
    if not rec.complete:
        notes.append("recording has no summary (not closed cleanly)")
    arm = rec.meta.get("arm")
    if not isinstance(arm, str):
        arm = next(iter(rec.cycles), None)
    indexes: list[Index] = []
    plots: list[Path] = []
    extra: dict[str, Any] = {"recording": mcap_path.name, "arm": arm}
    if experiment == "exp1":
        if arm is None or arm not in rec.cycles:
            raise ValueError(f"{mcap_path}: no cycles for arm {arm!r}")
        table = rec.cycles[arm]
        window = _window(rec.meta)
        normal = rec.meta.get("surface_normal")
        indexes = exp1_indexes(
            table, window=window, normal=None if normal is None else np.asarray(normal, float)
        )
        plots = plot_exp1(table, out)
        track = table.state == "track"
        extra["samples_track"] = int(track.sum())
        extra["window"] = None if window is None else list(window)
        lat = table.latency_s[track & np.isfinite(table.latency_s)]
        if lat.size:
            extra["latency_s_max"] = float(lat.max())
    else:
        notes.append(f"no index definition for {experiment!r} yet")
    doc = metrics_json(experiment, rate if rate is not None else math.nan, indexes, **extra)
    if rate is None:
        doc["outer_rate_hz"] = None
    doc["notes"] = notes
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return ReportResult(
        experiment=experiment,
        arm=arm,
        outer_rate_hz=rate,
        indexes=indexes,
        paper=PAPER_TABLE1.get(experiment, []),
        metrics_path=metrics_path,
        plots=plots,
        notes=notes,
    )


def print_report(result: ReportResult, console: Console) -> None:
    """Print the comparison with the paper's Table 1, then where the files went."""
    rate = "?" if result.outer_rate_hz is None else f"{result.outer_rate_hz:g} Hz"
    title = f"{result.experiment} (arm {result.arm}, outer loop {rate}) vs paper Table 1"
    if result.indexes:
        console.print(comparison_table(result.indexes, result.paper, title=title))
    for note in result.notes:
        console.print(f"[yellow]note:[/yellow] {note}")
    console.print(f"metrics: {result.metrics_path}")
    for p in result.plots:
        console.print(f"plot:    {p}")
