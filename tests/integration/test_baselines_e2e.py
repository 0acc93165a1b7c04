"""The baseline laws through the real daemon and sim (lockstep, EGM over loopback) on a short
exp1: the same phases, links, limits and recording as the paper's law."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w

from forceplan.service.analysis.telemetry import CycleTable, read_recording

from .processes import CONFIGS, running_cell

pytestmark = pytest.mark.integration

EXP1 = CONFIGS / "exp1_rigid_circle.toml"
DURATION_S = 10.0
K_SIM = 1.0e5  # N/m, exp1's [sim.contact] stiffness, also the position law's default belief


def _config(tmp_path: Path, law: str, truth: dict[str, Any] | None = None) -> Path:
    """exp1 with `law`, a DURATION_S task, and [sim.truth] replaced by `truth` if given. The
    daemon's feedback watchdog is raised above the sim's lockstep stall wait (2 s) so that a
    loaded machine cannot fault the run."""
    data = tomllib.loads(EXP1.read_text())
    data["safety"]["feedback_timeout"] = 5.0
    data["cell"]["urdf"] = str((EXP1.parent / data["cell"]["urdf"]).resolve())
    data["controller"]["law"] = law
    data["task"]["duration"] = DURATION_S
    if truth is not None:
        data["sim"]["truth"] = truth
    path = tmp_path / f"exp1_{law}.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def _run(config: Path, out: Path) -> tuple[int, CycleTable, list[str]]:
    with running_cell(config, out) as cell:
        code = cell.daemon.wait(timeout=240)
    recording = read_recording(out / "run.mcap")
    kinds = [e.kind for e in recording.events if e.arm == "rob1"]
    return code, recording.cycles["rob1"], kinds


def _tracking(table: CycleTable, after: float) -> CycleTable:
    track = table.state == "track"
    t0 = float(table.t[track][0])
    return table.select(track & (table.t >= t0 + after))


@pytest.mark.timeout(300)
def test_admittance_holds_contact_at_the_setpoint_in_exp1s_real_world(tmp_path: Path) -> None:
    # The shipped world: the plane 0.57 mm nearer than drawn, 1.5× stiffer, a 16 ms dead time.
    code, table, kinds = _run(_config(tmp_path, "admittance"), tmp_path / "run")
    assert code == 0 and "track->retract" in kinds and "->fault" not in " ".join(kinds)
    late = _tracking(table, after=2.0)
    assert float(np.ptp(late.t)) > DURATION_S - 3.0
    assert float(late.f[:, 2].min()) > 0.5  # never left the surface (contact_force)
    error = late.f_d[:, 2] - late.f[:, 2]
    rmse = float(np.sqrt(np.mean(error**2)))
    print(f"admittance: e_fz RMSE {rmse:.3f} N, min F {late.f[:, 2].min():.2f} N")
    assert rmse < 1.5  # N, a broad band around F_d (0.43 N over exp1's full circle)
    assert float(np.abs(late.x_f[:, 2]).max()) > 2e-4  # the admittance moved the reference


@pytest.mark.timeout(300)
def test_position_control_force_follows_the_plane_error(tmp_path: Path) -> None:
    # The plane 0.1 mm nearer than drawn, as stiff as drawn: pressing δ = F_d/k onto the drawn
    # plane, the probe sinks 0.1 mm deeper than planned, so F ≈ F_d + k · 0.1 mm = F_d + 10 N.
    offset = 1.0e-4
    normal = np.array(tomllib.loads(EXP1.read_text())["cell"]["surface"]["normal"])
    shift = [float(c) for c in offset * normal / np.linalg.norm(normal)]
    truth = {
        "enabled": True,
        "egm_dead_time_s": 0.016,
        "surface_stiffness_factor": 1.0,
        "surface_error": {"xyz": shift, "rpy": [0.0, 0.0, 0.0]},
    }
    code, table, kinds = _run(_config(tmp_path, "position", truth), tmp_path / "run")
    assert code == 0 and "->fault" not in " ".join(kinds)
    late = _tracking(table, after=2.0)
    excess = late.f[:, 2] - late.f_d[:, 2]
    print(f"position: F − F_d mean {excess.mean():.2f} N, std {excess.std():.2f} N")
    assert float(np.mean(excess)) == pytest.approx(K_SIM * offset, rel=0.35)
    # No force feedback: the reference is the path pressed by F_d / k, whatever is measured.
    depth = late.x_f[:, 2]
    assert depth == pytest.approx(late.f_d[:, 2] / K_SIM, rel=1e-6, abs=1e-9)
