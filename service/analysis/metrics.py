"""The paper's performance indexes (Sec. IV-D): RMSE, MAE and L∞ of an error signal.

``RMSE = sqrt(Σ e² / n)``, ``MAE = Σ |e| / n``, ``L∞ = max |e|``; Table 2 expresses them as a
percentage of the reference signal's maximum change (its ``span``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rich.table import Table

from forceplan.service.analysis.telemetry import CycleTable

__all__ = [
    "PAPER_TABLE1",
    "TRACK_STATE",
    "Index",
    "comparison_table",
    "exp1_indexes",
    "index",
    "metrics_json",
]

#: Supervisor state whose samples the indexes are computed over.
TRACK_STATE = "track"


@dataclass(frozen=True)
class Index:
    """RMSE, MAE and L∞ of one error signal, in ``unit``; ``span`` = reference's max change."""

    error: str
    rmse: float
    mae: float
    linf: float
    unit: str
    span: float | None = None

    def percent(self) -> dict[str, float] | None:
        """The indexes as % of ``span`` (the paper's Table 2), or None without a span."""
        if self.span is None or not self.span > 0.0:
            return None
        return {
            "rmse": 100.0 * self.rmse / self.span,
            "mae": 100.0 * self.mae / self.span,
            "linf": 100.0 * self.linf / self.span,
        }


def _span(reference: ArrayLike) -> float:
    """Maximum change of a reference: peak-to-peak, the largest per axis for (N, k)."""
    ref = np.asarray(reference, dtype=np.float64)
    if ref.ndim == 1:
        ref = ref[:, None]
    if ref.ndim != 2 or ref.shape[0] == 0:
        raise ValueError(f"reference must be (N,) or (N, k) with N > 0, got {ref.shape}")
    if not np.all(np.isfinite(ref)):
        raise ValueError("reference has non-finite samples")
    return float(np.max(np.ptp(ref, axis=0)))


def index(error_name: str, e: ArrayLike, unit: str, *, reference: ArrayLike | None = None) -> Index:
    """Indexes of a 1-D error signal ``e``. Raises ``ValueError`` if empty or non-finite."""
    arr = np.asarray(e, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{error_name}: error must be 1-D and non-empty, got shape {arr.shape}")
    bad = int(np.count_nonzero(~np.isfinite(arr)))
    if bad:
        raise ValueError(f"{error_name}: {bad} non-finite samples")
    a = np.abs(arr)
    return Index(
        error=error_name,
        rmse=float(np.sqrt(np.mean(arr * arr))),
        mae=float(np.mean(a)),
        linf=float(np.max(a)),
        unit=unit,
        span=None if reference is None else _span(reference),
    )


PAPER_TABLE1: dict[str, list[Index]] = {
    "exp1": [
        Index("e", 0.9040, 0.9010, 1.2708, "mm"),
        Index("e_fz", 0.5855, 0.4789, 1.8679, "N"),
    ],
    "exp2": [
        Index("e", 0.4540, 0.3978, 1.2021, "mm"),
        Index("e_fz", 4.1275, 2.0606, 12.1473, "N"),  # grasp
        Index("e_fx", 3.3133, 1.7894, 12.5179, "N"),  # insertion
    ],
    "exp3": [
        Index("e_ya", 2.1529, 1.9017, 3.1248, "mm"),
        Index("e_theta", 1.0498, 0.9965, 1.5648, "deg"),
        Index("e_fz", 2.0499, 1.4998, 4.6786, "N"),  # grasp
    ],
}


def exp1_indexes(
    rec: CycleTable,
    *,
    window: tuple[float, float] | None = None,
    normal: NDArray[np.float64] | None = None,
) -> list[Index]:
    """Experiment 1: ``e`` = ‖x − x_0‖ (mm) and ``e_fz`` = f_d,z − f_z (N, contact normal).

    With the surface ``normal``, ``e`` is also split into ``e_t``, the in-plane (tracking)
    part, and ``e_n``, the signed normal part (negative: below the undeformed surface — the
    contact's compliance under the force, not a tracking error). Neither is in the paper.

    Uses the samples in state ``track`` (and ``window[0] <= t <= window[1]`` if given); rows
    with non-finite values are left out. Raises ``ValueError`` if no sample remains.
    """
    mask = rec.state == TRACK_STATE
    if window is not None:
        t0, t1 = window
        mask &= (rec.t >= t0) & (rec.t <= t1)
    e_vec = (rec.x - rec.x_0) * 1e3
    x0_mm = rec.x_0 * 1e3
    e_fz = rec.f_d[:, 2] - rec.f[:, 2]
    fdz = rec.f_d[:, 2]
    finite = (
        np.all(np.isfinite(e_vec), axis=1) & np.all(np.isfinite(x0_mm), axis=1) & np.isfinite(e_fz)
    )
    mask &= finite
    if not np.any(mask):
        where = "" if window is None else f" in window {window}"
        raise ValueError(f"no finite samples in state {TRACK_STATE!r}{where}")
    indexes = [
        index("e", np.linalg.norm(e_vec[mask], axis=1), "mm", reference=x0_mm[mask]),
        index("e_fz", e_fz[mask], "N", reference=fdz[mask]),
    ]
    if normal is not None:
        n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
        e_n = e_vec[mask] @ n
        e_t = np.linalg.norm(e_vec[mask] - np.outer(e_n, n), axis=1)
        indexes += [
            index("e_t", e_t, "mm", reference=x0_mm[mask]),
            index("e_n", e_n, "mm"),
        ]
    return indexes


def _clean(v: float) -> float | None:
    return v if math.isfinite(v) else None


def metrics_json(
    experiment: str, outer_rate_hz: float, indexes: Sequence[Index], **extra: Any
) -> dict[str, Any]:
    """A JSON-ready summary: experiment, outer rate, indexes (with % of span), extras."""
    return {
        "experiment": experiment,
        "outer_rate_hz": outer_rate_hz,
        "indexes": [
            {
                "error": ix.error,
                "rmse": _clean(ix.rmse),
                "mae": _clean(ix.mae),
                "linf": _clean(ix.linf),
                "unit": ix.unit,
                "span": ix.span,
                "percent": ix.percent(),
            }
            for ix in indexes
        ],
        **extra,
    }


def _cell(ours: float, paper: float) -> str:
    style = "green" if ours < paper else ("red" if ours > paper else "")
    text = f"{ours:.4f}"
    return f"[{style}]{text}[/{style}]" if style else text


def comparison_table(
    indexes: Sequence[Index], paper: Sequence[Index], *, title: str = "Performance indexes"
) -> Table:
    """A Table-1-style table: ours beside the paper's, lower is better (green when ours)."""
    table = Table(title=title)
    table.add_column("error")
    for name in ("RMSE", "MAE", "L∞"):
        table.add_column(f"{name} ours", justify="right")
        table.add_column(f"{name} paper", justify="right")
    table.add_column("unit")
    table.add_column("better")
    by_name = {p.error: p for p in paper}
    for ix in indexes:
        ref = by_name.get(ix.error)
        if ref is None or ref.unit != ix.unit:
            table.add_row(
                ix.error,
                f"{ix.rmse:.4f}",
                "—",
                f"{ix.mae:.4f}",
                "—",
                f"{ix.linf:.4f}",
                "—",
                ix.unit,
                "—",
            )
            continue
        pairs = [(ix.rmse, ref.rmse), (ix.mae, ref.mae), (ix.linf, ref.linf)]
        wins = sum(o < p for o, p in pairs)
        verdict = "ours" if wins == 3 else ("paper" if wins == 0 else f"ours {wins}/3")
        cells: list[str] = []
        for o, p in pairs:
            cells += [_cell(o, p), f"{p:.4f}"]
        table.add_row(ix.error, *cells, ix.unit, verdict)
    return table
