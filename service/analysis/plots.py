"""Experiment plots like the paper's Figs. 4–7 (matplotlib, Agg, no display needed).

Time is robot time from the first recorded cycle. The whole run is shown with its phases
shaded and its events marked; the error plots span only the window the indexes cover (the
track phase) and say so in their titles. Style: `plot_style.py`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from forceplan.service.analysis import plot_style as style
from forceplan.service.analysis.coverage import phases
from forceplan.service.analysis.telemetry import CycleTable, Event

__all__ = ["plot_exp1"]


class _Run:
    """One arm's run as the plots need it: times from the first cycle, mm, marks, window."""

    def __init__(
        self,
        rec: CycleTable,
        events: Sequence[Event],
        window: tuple[float, float] | None,
        normal: NDArray[np.float64] | None,
    ) -> None:
        self.rec = rec
        self.normal = None if normal is None else normal / np.linalg.norm(normal)
        self.origin = float(rec.t[0]) if len(rec) else 0.0
        self.t = rec.t - self.origin
        self.x = rec.x * 1e3
        self.x0 = rec.x_0 * 1e3
        self.phases = phases(rec)
        self.marks = style.marks(events, self.origin)
        self.window = window
        if window is None:
            self.in_window: NDArray[np.bool_] = np.ones(len(rec), dtype=bool)
        else:
            self.in_window = (rec.t >= window[0]) & (rec.t <= window[1])

    def window_text(self) -> str:
        if self.window is None:
            return "whole run"
        a, b = (w - self.origin for w in self.window)
        return f"track phase, t = {a:.1f}–{b:.1f} s: the window of the table"

    def decorate(self, axes: Sequence[Axes], *, windowed: bool = False) -> None:
        """Phases and events on each axis; names and labels on the first only."""
        for i, ax in enumerate(axes):
            if not windowed:
                style.shade_phases(ax, self.phases, self.origin, names=i == 0)
            items = self.marks
            if windowed and np.any(self.in_window):
                lo, hi = self.t[self.in_window][[0, -1]]
                items = [m for m in items if lo <= m.t <= hi]
            style.draw_marks(ax, items, labels=i == 0)


def plot_exp1(
    rec: CycleTable,
    out_dir: Path,
    *,
    events: Sequence[Event] = (),
    window: tuple[float, float] | None = None,
    normal: NDArray[np.float64] | None = None,
) -> list[Path]:
    """Write exp1 PNGs (3-D path, x/y/z, position error, force) into ``out_dir``.

    ``window`` (robot time, s) is what the indexes cover; the error plots show only it. With
    the surface ``normal`` the position error is split as the table splits it (e_t, e_n).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    run = _Run(rec, events, window, normal)
    return [
        _path3d(run, out_dir / "exp1_path3d.png"),
        _xyz(run, out_dir / "exp1_xyz.png"),
        _position_error(run, out_dir / "exp1_position_error.png"),
        _force(run, out_dir / "exp1_force.png"),
    ]


def _path3d(run: _Run, path: Path) -> Path:
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    x, x0, w = run.x, run.x0, run.in_window
    ax.plot(x[:, 0], x[:, 1], x[:, 2], **style.MEASURED)
    ax.plot(x0[w, 0], x0[w, 1], x0[w, 2], **{**style.DESIRED, "label": "desired (track)"})
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title("End-effector position, whole run (Fig. 4)")
    ax.legend(loc="upper left")
    return style.save(fig, path)


def _xyz(run: _Run, path: Path) -> Path:
    fig, axes = style.new_figure(3)
    for i, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(run.t, run.x[:, i], **style.MEASURED)
        ax.plot(run.t, run.x0[:, i], **style.DESIRED)
        ax.set_ylabel(f"{name} [mm]")
        ax.sharex(axes[0])
    run.decorate(axes)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[0].set_title("Cartesian coordinates, whole run (Fig. 5)", pad=26)
    axes[-1].set_xlabel("t [s] (robot time from the first cycle)")
    return style.save(fig, path)


def _position_error(run: _Run, path: Path) -> Path:
    fig, (ax,) = style.new_figure(1, height=4.6)
    w = run.in_window
    err = run.x[w] - run.x0[w]
    t = run.t[w]
    thin: dict[str, Any] = {"linewidth": 0.6, "zorder": 2}
    if run.normal is None:
        for i, name in enumerate("xyz"):
            ax.plot(t, err[:, i], color=style.COMPONENTS[i], label=f"e_{name}", **thin)
    else:
        e_n = err @ run.normal
        e_t = np.linalg.norm(err - np.outer(e_n, run.normal), axis=1)
        ax.plot(t, e_t, color=style.COMPONENTS[0], label="e_t: in the plane (tracking)", **thin)
        ax.plot(t, e_n, color=style.COMPONENTS[2], label="e_n: along the normal", **thin)
    ax.plot(t, np.linalg.norm(err, axis=1), **style.ERROR, label="e = ‖x − x_0‖")
    run.decorate([ax], windowed=True)
    ax.set_xlabel("t [s] (robot time from the first cycle)")
    ax.set_ylabel("position error [mm]")
    ax.set_title(f"Position error (Fig. 6) over the {run.window_text()}", fontsize=10)
    fig.legend(loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    return style.save(fig, path)


def _force(run: _Run, path: Path) -> Path:
    fig, (ax_f, ax_e) = style.new_figure(2)
    rec = run.rec
    ax_f.plot(run.t, rec.f[:, 2], **style.MEASURED)
    ax_f.plot(run.t, rec.f_d[:, 2], **style.DESIRED)
    ax_f.set_ylabel("F_z [N]")
    ax_f.set_title("Force along the contact normal, whole run (Fig. 7)", pad=26)
    ax_f.legend(loc="lower right", fontsize=8)
    run.decorate([ax_f])
    w = run.in_window
    ax_e.plot(run.t[w], rec.f_d[w, 2] - rec.f[w, 2], **style.ERROR)
    run.decorate([ax_e], windowed=True)
    ax_e.set_ylabel("e_Fz = F_d,z − F_z [N]")
    ax_e.set_title(f"Force error over the {run.window_text()}", fontsize=10)
    ax_e.set_xlabel("t [s] (robot time from the first cycle)")
    return style.save(fig, path)
