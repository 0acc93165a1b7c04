"""Load identification on synthetic static readings: recovery, refusal, the proposal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceplan.service.core.load_ident import (
    LoadIdentError,
    excitation,
    fit_load,
    propose_orientations,
)
from forceplan.service.core.wrench import ToolLoad, WrenchProcessor

G = np.array([0.0, 0.0, -9.81])
R_DOWN = np.diag([1.0, -1.0, -1.0])  # tool z pointing down
NOMINAL_COM = np.array([0.0, 0.0, 0.08])
TRUE_COM = NOMINAL_COM + np.array([0.018, -0.024, 0.0])  # 30 mm off the nominal
BIAS = np.array([0.3, -0.2, 0.5, 0.01, -0.01, 0.005])


def readings(
    rotations: list[np.ndarray],
    mass: float,
    com: np.ndarray,
    per_pose: int,
    rng: np.random.Generator,
    noise_f: float = 0.05,
    noise_t: float = 0.005,
) -> tuple[np.ndarray, np.ndarray]:
    rs, ws = [], []
    for r in rotations:
        f = r.T @ (mass * G)
        clean = np.concatenate([f, np.cross(com, f)]) + BIAS
        for _ in range(per_pose):
            noise = rng.standard_normal(6) * np.array([noise_f] * 3 + [noise_t] * 3)
            rs.append(r)
            ws.append(clean + noise)
    return np.array(rs), np.array(ws)


def rot(axis: list[float], angle: float) -> np.ndarray:
    k = np.array(axis) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    out: np.ndarray = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_a_13_kg_tool_30_mm_off_nominal_from_noisy_readings(seed: int) -> None:
    rng = np.random.default_rng(seed)
    poses = propose_orientations(rot([1, 0, 0], 0.4) @ R_DOWN)
    r, w = readings(poses, 1.3, TRUE_COM, per_pose=20, rng=rng)
    fit = fit_load(r, w)
    assert abs(fit.mass - 1.3) < 0.02 * 1.3
    assert np.linalg.norm(fit.com - TRUE_COM) < 0.002
    np.testing.assert_allclose(fit.bias[:3], BIAS[:3], atol=0.05)
    np.testing.assert_allclose(fit.bias[3:], BIAS[3:], atol=0.005)
    assert 0.03 < fit.residual_force_rms < 0.07  # the noise, not a model error
    assert fit.samples == len(poses) * 20 and fit.condition < 20


def test_identified_load_brings_the_free_space_reading_back_within_the_noise() -> None:
    rng = np.random.default_rng(7)
    r, w = readings(propose_orientations(R_DOWN), 1.3, TRUE_COM, per_pose=20, rng=rng)
    fit = fit_load(r, w)
    new_pose = rot([0.3, 1.0, 0.2], 0.9) @ R_DOWN  # an orientation the fit never saw
    _, check = readings([new_pose], 1.3, TRUE_COM, per_pose=1, rng=rng, noise_f=0.0, noise_t=0.0)
    nominal = WrenchProcessor(ToolLoad(1.0, NOMINAL_COM), cutoff_hz=math.inf)
    nominal.tare(w[0], r[0])
    identified = WrenchProcessor(fit.tool, cutoff_hz=math.inf)
    identified.tare(w[0], r[0])
    off = float(np.linalg.norm(nominal.process(check[0], new_pose, 0.0)[:3]))
    left = float(np.linalg.norm(identified.process(check[0], new_pose, 0.0)[:3]))
    assert off > 1.0  # the nominal 1.0 kg leaves newtons
    assert left < 0.15  # the identified load: within the tare's own noise (0.05 N per axis)


def test_refuses_one_orientation_repeated() -> None:
    r, w = readings([R_DOWN], 1.3, TRUE_COM, per_pose=50, rng=np.random.default_rng(0))
    with pytest.raises(LoadIdentError, match="do not excite"):
        fit_load(r, w)


def test_refuses_rotations_about_gravity_only() -> None:
    poses = [rot([0, 0, 1], a) @ R_DOWN for a in np.linspace(0, 2 * math.pi, 8)]
    assert excitation(np.array(poses)) == math.inf
    r, w = readings(poses, 1.3, TRUE_COM, per_pose=5, rng=np.random.default_rng(0))
    with pytest.raises(LoadIdentError, match="0 of the 2 directions"):
        fit_load(r, w)


def test_refuses_two_orientations_which_leave_the_com_along_one_axis_unseen() -> None:
    poses = [R_DOWN, rot([1, 0, 0], 0.8) @ R_DOWN]
    r, w = readings(poses, 1.3, TRUE_COM, per_pose=20, rng=np.random.default_rng(0))
    with pytest.raises(LoadIdentError, match="1 of the 2 directions"):
        fit_load(r, w)


def test_refuses_nearly_degenerate_tilts_by_condition() -> None:
    poses = [R_DOWN, rot([1, 0, 0], 0.01) @ R_DOWN, rot([0, 1, 0], 0.01) @ R_DOWN]
    assert 100 < excitation(np.array(poses)) < math.inf
    r, w = readings(poses, 1.3, TRUE_COM, per_pose=20, rng=np.random.default_rng(0))
    with pytest.raises(LoadIdentError, match="changes too little"):
        fit_load(r, w)
    fit = fit_load(r, w, max_condition=math.inf)  # forced: it fits, but badly
    assert fit.condition > 100


def test_refuses_no_load_and_bad_input() -> None:
    poses = propose_orientations(R_DOWN)
    r, w = readings(poses, 0.0, TRUE_COM, per_pose=3, rng=np.random.default_rng(0))
    with pytest.raises(LoadIdentError, match="no tool"):
        fit_load(r, w)
    with pytest.raises(ValueError, match="shape"):
        fit_load(r, w[:-1])
    with pytest.raises(ValueError, match="not rotation"):
        fit_load(r * 2.0, w)
    w[3, 2] = math.nan
    with pytest.raises(ValueError, match="finite"):
        fit_load(r, w)


def test_proposal_is_well_conditioned_and_refuses_a_tiny_tilt() -> None:
    for start in (R_DOWN, rot([1, 0, 0], 0.76) @ R_DOWN, np.eye(3)):
        poses = propose_orientations(start)
        assert len(poses) == 7
        np.testing.assert_allclose(poses[0], start)
        assert excitation(np.array(poses)) < 10
        for p in poses[1:]:  # each tilted by the same angle from the start
            angle = math.acos((np.trace(p @ start.T) - 1) / 2)
            assert angle == pytest.approx(math.radians(40.0))
    with pytest.raises(LoadIdentError, match="tilt more"):
        propose_orientations(R_DOWN, tilt=0.001)
