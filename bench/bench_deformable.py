"""Proposition 2 on a deformable contact: measured vs eq. 37 (decay) and eq. 39 (ramp error).

.venv/bin/python bench/bench_deformable.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from common import REPO, machine

from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.analysis.theory import (
    fit_decay_rate,
    mean_force_error,
    predicted_decay_rate,
    predicted_ramp_error,
)
from forceplan.service.config import load_experiment
from tests.integration.processes import running_cell

KF = 5000.0  # configs/deformable_press.toml [sim.contact].stiffness
RAMP = 0.5  # N/s, its second force stage


def main() -> None:
    config_path = REPO / "configs" / "deformable_press.toml"
    config = load_experiment(config_path)
    out = Path(tempfile.mkdtemp(prefix="forceplan-deformable-"))
    with running_cell(config_path, out) as cell:
        cell.daemon.wait(timeout=600)
    table = read_recording(out / "run.mcap").cycles["rob1"]
    kp = float(config.controller.gain_vector("kp")[2])
    ki = float(config.controller.gain_vector("ki")[2])
    t0 = float(table.t[table.state == "track"][0])
    fit = fit_decay_rate(table, t0, t0 + 20.0)
    rate = predicted_decay_rate(kp, ki, KF)
    steady = mean_force_error(table, t0 + 32.0, t0 + 40.0)
    ramp = predicted_ramp_error(RAMP, ki, KF)
    print(f"machine: {machine()}")
    print(
        f"k_p {kp:g} m/N, k_i {ki:g} m/(N s), k_f {KF:g} N/m, "
        f"outer {config.controller.outer_rate_hz:g} Hz"
    )
    print(
        f"eq. 37 decay rate: measured {fit.rate:.4f} 1/s over {fit.t_start - t0:.1f}–"
        f"{fit.t_end - t0:.1f} s ({fit.samples} samples), predicted {rate:.4f} 1/s, "
        f"ratio {fit.rate / rate:.3f}"
    )
    print(
        f"eq. 39 ramp error: measured {steady:.4f} N (mean over 32–40 s), predicted {ramp:.4f} N, "
        f"ratio {steady / ramp:.3f}"
    )


if __name__ == "__main__":
    main()
