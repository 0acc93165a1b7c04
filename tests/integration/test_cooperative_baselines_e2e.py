"""The baselines on the two-arm cell through the real daemon and sim (lockstep, EGM over
loopback): exp3's grasp of the ball (stage 1 only, F_rz = 35 (1 − e^(−0.5 τ)) N), with the
same phases (transfer, settle, close, hold, release), links and recording as the PI law."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w

from forceplan.service.analysis.telemetry import CycleTable, read_recording
from forceplan.service.baseline_config import critically_damped
from forceplan.service.processes import running_cell

from .processes import CONFIGS

pytestmark = pytest.mark.integration

EXP3 = CONFIGS / "exp3_basketball.toml"
DURATION_S = 12.0
GRASP = 6.7e3  # N/m: pad, ball, pad (configs/exp3_basketball.toml's comments)


def _config(tmp_path: Path, controller: dict[str, Any]) -> Path:
    data = tomllib.loads(EXP3.read_text())
    data["cell"]["urdf"] = str((EXP3.parent / data["cell"]["urdf"]).resolve())
    data["controller"].update(controller)
    data["task"]["duration"] = DURATION_S
    data["task"]["stages"] = data["task"]["stages"][:1]
    path = tmp_path / f"exp3_{controller['law']}.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def _run(config: Path, out: Path) -> tuple[int, CycleTable, list[str], dict[str, Any]]:
    with running_cell(config, out, sim_args=("--truth", str(out))) as cell:
        code = cell.daemon.wait(timeout=400)
    recording = read_recording(out / "run.mcap")
    kinds = [e.kind for e in recording.events if e.arm == "rob1"]
    truth = json.loads((out / "sim_truth.json").read_text())
    return code, recording.cycles["object"], kinds, truth


def _late(table: CycleTable) -> CycleTable:
    return table.select(table.extra["tau"] > DURATION_S - 2.0)


@pytest.mark.timeout(500)
def test_the_admittance_grasps_the_ball_to_its_setpoint_and_releases_it(tmp_path: Path) -> None:
    mass, ratio = critically_damped(GRASP, 200.0, 2.5)
    tuning = {"mass": mass, "damping_ratio": ratio, "stiffness": 200.0}
    config = _config(tmp_path, {"law": "admittance", "admittance": tuning})
    code, table, kinds, truth = _run(config, tmp_path / "run")
    assert code == 0 and "track->retract" in kinds and "->fault" not in " ".join(kinds)
    assert truth["object_dropped"] is False
    late = _late(table)
    error = late.f_d[:, 2] - late.f[:, 2]
    print(f"admittance: grasp error {error.mean():.2f} N, x_f {late.x_f[:, 2].mean() * 1e3:.2f} mm")
    assert float(np.abs(error).max()) < 4.0  # N of 35 (the spring's bias K x ≈ 1 N)
    assert float(late.x_f[:, 2].mean()) > 2e-3  # the squeeze came from the admittance


@pytest.mark.timeout(500)
def test_position_control_squeezes_by_its_belief_not_by_the_force(tmp_path: Path) -> None:
    # The user believes the grasp 1.5× stiffer than it is: the pads close δ = F_rd / 1e4 N/m,
    # the real 6.7 kN/m grasp gives about 2/3 of F_rd, and nothing corrects it.
    belief = 1.5 * GRASP
    config = _config(tmp_path, {"law": "position", "position": {"contact_stiffness": belief}})
    code, table, kinds, truth = _run(config, tmp_path / "run")
    assert code == 0 and "->fault" not in " ".join(kinds)
    assert truth["object_dropped"] is False
    late = _late(table)
    assert late.x_f[:, 2] == pytest.approx(late.f_d[:, 2] / belief, rel=1e-6)
    ratio = float(np.mean(late.f[:, 2] / late.f_d[:, 2]))
    print(f"position: grasp {ratio:.2f} of its setpoint")
    assert 0.45 < ratio < 0.85
