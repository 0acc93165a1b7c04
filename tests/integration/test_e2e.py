"""End to end over real UDP: the daemon and the sim as two processes on loopback."""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from forceplan.service.analysis.metrics import exp1_indexes
from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.analysis.theory import (
    fit_decay_rate,
    mean_force_error,
    predicted_decay_rate,
    predicted_ramp_error,
)
from forceplan.service.config import load_experiment

from .processes import CONFIGS, REPO, progress, running_cell

pytestmark = pytest.mark.integration


def _demo(out: Path, *extra: str) -> dict[str, dict[str, Any]]:
    """Run `forceplan demo exp1 --fast` as a user would; the indexes of its metrics.json."""
    command = [
        sys.executable,
        "-m",
        "forceplan.service.cli",
        "demo",
        "exp1",
        "--fast",
        "--out",
        str(out),
    ]
    result = subprocess.run(
        [*command, *extra], cwd=REPO, capture_output=True, text=True, timeout=550
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "paper" in result.stdout  # the Table-1-style comparison was printed
    assert "100 %" in result.stdout and "rob1: done" in result.stdout  # the bar's final state
    assert "covers: phase track" in result.stdout and "caveat" not in result.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["experiment"] == "exp1"
    assert metrics["outer_rate_hz"] == 25
    return {index["error"]: index for index in metrics["indexes"]}


@pytest.fixture(scope="module")
def egm_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, dict[str, Any]]]:
    out = tmp_path_factory.mktemp("demo") / "run"
    return out, _demo(out)


# exp1 in lockstep, seed 1 (the demo's), in the sim's real world ([sim.truth]): e RMSE
# 0.5309 mm, L∞ 0.6575 mm; e_fz RMSE 0.2431 N, L∞ 1.6866 N; e_t RMSE 0.115 mm (README's table).
# Before the real world landed e was 0.106 mm and e_fz 0.084 N, 8× below the paper's row
# (0.904 mm, 0.5855 N RMSE): the paper's row could not catch a regression. Most of e is now the
# plane's offset, which the service cannot see; that part is derived below (e_n), and what
# the controller makes (e_t, e_fz) gets twice what we measure: the sim's world may get more
# realistic errors, and more than 2× is a regression to look at.
E_T_RMSE_MAX_MM = 0.23
E_FZ_RMSE_MAX_N = 0.49
E_FZ_LINF_MAX_N = 3.4


def _expected_normal_error_mm(config: Path) -> float:
    """RMS of e_n = (x − x_0)·n over the circle, from the file's [sim.truth] alone.

    The tip rests on the true plane (point p_0 + Δp, normal R(rpy) n), sunk F_d/k into it
    with k = stiffness × surface_stiffness_factor; x_0 runs on the drawn plane, so
    e_n(τ) = n'·(p_0' − x_0(τ)) / (n'·n) − F_d(τ)/k. Circle (paper): x_0 = c + r (sin w,
    cos φ cos w, sin φ cos w), w = 2πτ/60 s, r = 40 mm, φ = 43.5°; F_d = 1 + 9 (1 − e^(−τ/10 s))
    N. exp1's file gives: offset n'·Δp = 0.572 mm, tilt |n' − n| = 1.33 mrad (±0.053 mm over
    the circle), k = 1.5e5 N/m (0.007–0.067 mm sunk): e_n RMS = 0.518 mm."""
    raw = tomllib.loads(config.read_text())
    surface, truth = raw["cell"]["surface"], raw["sim"]["truth"]
    n, p0 = np.array(surface["normal"]), np.array(surface["point"])
    n_true = pin.rpy.rpyToMatrix(*truth["surface_error"]["rpy"]) @ n
    p_true = p0 + np.array(truth["surface_error"]["xyz"])
    k = raw["sim"]["contact"]["stiffness"] * truth["surface_stiffness_factor"]
    tau = np.linspace(0.0, 60.0, 6001)
    w, phi, r = 2 * np.pi * tau / 60.0, np.radians(43.5), 0.040
    x_0 = p0 + r * np.stack([np.sin(w), np.cos(phi) * np.cos(w), np.sin(phi) * np.cos(w)], 1)
    f_d = 1.0 + 9.0 * (1.0 - np.exp(-tau / 10.0))
    e_n = (p_true - x_0) @ n_true / (n_true @ n) - f_d / k
    return float(np.sqrt(np.mean(e_n**2))) * 1e3


@pytest.mark.timeout(600)
def test_demo_exp1_fast_stays_near_what_we_measure(
    egm_demo: tuple[Path, dict[str, dict[str, Any]]],
) -> None:
    out, indexes = egm_demo
    print({name: (index["rmse"], index["linf"]) for name, index in indexes.items()})
    assert indexes["e"]["unit"] == "mm"
    e_n = _expected_normal_error_mm(CONFIGS / "exp1_rigid_circle.toml")
    assert indexes["e_n"]["rmse"] == pytest.approx(e_n, rel=0.1)
    assert indexes["e_t"]["rmse"] <= E_T_RMSE_MAX_MM
    # e = √(e_n² + e_t²), the paper's index: within what the two bounds above allow.
    assert 0.9 * e_n <= indexes["e"]["rmse"] <= math.hypot(1.1 * e_n, E_T_RMSE_MAX_MM)
    assert indexes["e_fz"]["rmse"] <= E_FZ_RMSE_MAX_N
    assert indexes["e_fz"]["linf"] <= E_FZ_LINF_MAX_N
    for name in ("exp1_force.png", "exp1_xyz.png", "exp1_position_error.png", "run.mcap"):
        assert (out / name).stat().st_size > 1000
    recording = read_recording(out / "run.mcap")
    assert recording.complete
    table = recording.cycles["rob1"]
    track = table.state == "track"
    assert 59.0 < float(np.ptp(table.t[track])) < 61.0  # one full circle was tracked
    # each cycle's arrival on this machine's monotonic clock (the sim's clock too): in order,
    # and in the past
    arrived = table.extra["arrived_mono_s"]
    assert np.all(np.isfinite(arrived)) and np.all(np.diff(arrived) > 0.0)
    assert arrived[0] > 0.0 and arrived[-1] < time.monotonic()


@pytest.mark.timeout(600)
def test_demo_exp1_over_zenoh_matches_egm_within_ten_percent(
    egm_demo: tuple[Path, dict[str, dict[str, Any]]], tmp_path: Path
) -> None:
    _, over_egm = egm_demo
    over_zenoh = _demo(tmp_path / "run", "--transport", "zenoh")
    daemon_log = (tmp_path / "run" / "daemon.log").read_text()
    assert "zenoh://" in daemon_log  # the robot link really was zenoh
    for error in ("e", "e_fz"):
        for norm in ("rmse", "mae", "linf"):
            assert over_zenoh[error][norm] == pytest.approx(over_egm[error][norm], rel=0.1)


@pytest.mark.timeout(300)
def test_sigterm_mid_task_retracts_holds_and_closes_the_recording(tmp_path: Path) -> None:
    config = CONFIGS / "exp1_rigid_circle.toml"
    with running_cell(config, tmp_path, exit_when_done=False) as cell:
        for arms in progress(cell):
            arm = arms["rob1"]
            if arm["state"] == "track" and arm["task_t"] > 3.0:
                break
        else:
            pytest.fail("the task never reached track")
        # Garbage from a stranger mid-task is dropped and counted; the task goes on.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
            for payload in (b"", b"\x00" * 3, b"\xff" * 2000, b"not protobuf at all"):
                stranger.sendto(payload, ("127.0.0.1", cell.port))
        for arms in progress(cell):
            if arms["rob1"]["task_t"] > 5.0:
                assert arms["rob1"]["state"] == "track"
                break
        cell.daemon.send_signal(signal.SIGTERM)
        assert cell.daemon.wait(timeout=60) == 0
        assert cell.sim.poll() is None  # the robot is still there, holding
    assert "foreign_peer" in (tmp_path / "daemon.log").read_text()
    recording = read_recording(tmp_path / "run.mcap")
    assert recording.complete
    kinds = [event.kind for event in recording.events]
    assert kinds[-2:] == ["track->retract", "retract->done"]
    table = recording.cycles["rob1"]
    surface = load_experiment(config).cell.surface
    assert surface is not None
    height = (table.x[-1] - np.array(surface.point)) @ np.array(surface.normal)
    assert height > 0.02  # retracted off the plane before exiting
    assert abs(table.f[-1, 2]) < 1.0


@pytest.mark.timeout(600)
def test_deformable_contact_follows_eq_37_and_eq_39(tmp_path: Path) -> None:
    config_path = CONFIGS / "deformable_press.toml"
    config = load_experiment(config_path)
    with running_cell(config_path, tmp_path) as cell:
        assert cell.daemon.wait(timeout=500) == 0
    table = read_recording(tmp_path / "run.mcap").cycles["rob1"]
    kp = config.controller.gain_vector("kp")[2]
    ki = config.controller.gain_vector("ki")[2]
    kf = 5000.0  # [sim.contact].stiffness in the same file
    track = table.state == "track"
    t0 = float(table.t[track][0])
    fit = fit_decay_rate(table, t0, t0 + 20.0)
    assert fit.rate == pytest.approx(predicted_decay_rate(kp, ki, kf), rel=0.2)
    steady = mean_force_error(table, t0 + 32.0, t0 + 40.0)
    assert steady == pytest.approx(predicted_ramp_error(0.5, ki, kf), rel=0.2)


@pytest.mark.timeout(300)
def test_pose_targets_with_speed_feedforward_track_as_well(tmp_path: Path) -> None:
    # The same task, streamed as TCP poses (the robot solves the IK), over a shorter circle.
    text = (CONFIGS / "exp1_rigid_circle.toml").read_text()
    urdf = (CONFIGS / "robots" / "irb2400.urdf").resolve()
    text = text.replace('urdf = "robots/irb2400.urdf"', f'urdf = "{urdf}"')
    text = text.replace('command_mode = "joint"', 'command_mode = "pose"')
    text = text.replace("duration = 60.0", "duration = 15.0")
    config = tmp_path / "exp1_pose.toml"
    config.write_text(text)
    with running_cell(config, tmp_path / "run") as cell:
        assert cell.daemon.wait(timeout=250) == 0
    table = read_recording(tmp_path / "run" / "run.mcap").cycles["rob1"]
    e, e_fz = exp1_indexes(table)
    assert float(np.ptp(table.t[table.state == "track"])) > 14.0
    # e is measured against the drawn plane; the sim's real one ([sim.truth]) is this far off
    surface = load_experiment(config).cell.surface
    assert surface is not None
    moved = tomllib.loads(text)["sim"]["truth"]["surface_error"]["xyz"]
    offset_mm = 1e3 * abs(float(np.array(surface.normal) @ np.array(moved)))
    assert e.rmse < 0.5 + offset_mm  # mm
    assert e_fz.rmse < 0.5  # N


def test_report_recomputes_the_table_from_the_recording(
    egm_demo: tuple[Path, dict[str, dict[str, Any]]], tmp_path: Path
) -> None:
    out, indexes = egm_demo
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "forceplan.service.cli",
            "report",
            str(out / "run.mcap"),
            "--out",
            str(tmp_path),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "0.9040" in result.stdout  # beside the paper's row
    again = json.loads((tmp_path / "metrics.json").read_text())
    assert {i["error"]: i["rmse"] for i in again["indexes"]} == {
        name: index["rmse"] for name, index in indexes.items()
    }
    assert (tmp_path / "exp1_force.png").stat().st_size > 1000


@pytest.mark.timeout(600)
def test_netft_force_source_gives_the_egm_figures(
    egm_demo: tuple[Path, dict[str, dict[str, Any]]], tmp_path: Path
) -> None:
    """exp1 with rob1's force from the sim's Net F/T box (RDT on loopback) instead of EGM's
    measuredForce: the same sensor model and seed, so the figures agree within 10 %."""
    _, egm = egm_demo
    netft = _demo(tmp_path / "run", "--config", str(CONFIGS / "exp1_rigid_circle_netft.toml"))
    for error in ("e", "e_fz"):
        assert netft[error]["rmse"] == pytest.approx(egm[error]["rmse"], rel=0.10), error
    log = (tmp_path / "run" / "daemon.log").read_text()
    assert "netft_records" not in log  # counted as data, not as drops
