"""Experiment plots like the paper's Figs. 4–7 (matplotlib, Agg, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from forceplan.service.analysis.telemetry import CycleTable

__all__ = ["plot_exp1"]

_DESIRED = {"linestyle": "--", "color": "tab:red", "label": "desired"}
_MEASURED = {"linestyle": "-", "color": "tab:blue", "label": "measured"}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def plot_exp1(rec: CycleTable, out_dir: Path) -> list[Path]:
    """Write exp1 PNGs (3-D path, x/y/z, position error, force) into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t = rec.t - (rec.t[0] if len(rec) else 0.0)
    x = rec.x * 1e3
    x0 = rec.x_0 * 1e3
    paths: list[Path] = []

    fig = Figure(figsize=(6, 5))
    ax3 = fig.add_subplot(projection="3d")
    ax3.plot(x0[:, 0], x0[:, 1], x0[:, 2], **_DESIRED)
    ax3.plot(x[:, 0], x[:, 1], x[:, 2], **_MEASURED)
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    ax3.set_title("End-effector position (Fig. 4)")
    ax3.legend()
    paths.append(_save(fig, out_dir / "exp1_path3d.png"))

    fig = Figure(figsize=(7, 6), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for i, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(t, x0[:, i], **_DESIRED)
        ax.plot(t, x[:, i], **_MEASURED)
        ax.set_ylabel(f"{name} [mm]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title("Cartesian coordinates (Fig. 5)")
    axes[-1].set_xlabel("t [s]")
    paths.append(_save(fig, out_dir / "exp1_xyz.png"))

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    err = x - x0
    for i, name in enumerate("xyz"):
        ax.plot(t, err[:, i], linewidth=0.8, label=f"e_{name}")
    ax.plot(t, np.linalg.norm(err, axis=1), color="k", linewidth=1.0, label="‖e‖")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [mm]")
    ax.set_title("Position error (Fig. 6)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right")
    paths.append(_save(fig, out_dir / "exp1_position_error.png"))

    fig = Figure(figsize=(7, 6), layout="constrained")
    ax_f, ax_e = fig.subplots(2, 1, sharex=True)
    ax_f.plot(t, rec.f_d[:, 2], **_DESIRED)
    ax_f.plot(t, rec.f[:, 2], **_MEASURED)
    ax_f.set_ylabel("F_z [N]")
    ax_f.set_title("Force tracking along the contact normal (Fig. 7)")
    ax_f.legend(loc="lower right")
    ax_f.grid(True, alpha=0.3)
    ax_e.plot(t, rec.f_d[:, 2] - rec.f[:, 2], color="k", linewidth=0.8)
    ax_e.set_ylabel("e_Fz [N]")
    ax_e.set_xlabel("t [s]")
    ax_e.grid(True, alpha=0.3)
    paths.append(_save(fig, out_dir / "exp1_force.png"))
    return paths
