"""Physics of the simulated IRB 2400 in virtual time (no sockets): servo, contact, supervision."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.config import ContactConfig
from forceplan.sim_robot.contact import PlaneContact
from forceplan.sim_robot.motion import Mci, SimpleCommand
from forceplan.sim_robot.scenarios import make_cell, servo_sinusoid_error, surface_target

NO_CONTACT = {"sim": {"contact": {"kind": "none"}}}


def press(cell: Cell, q: np.ndarray, seconds: float) -> None:
    for _ in range(round(seconds / cell.cycle_s)):
        cell.accept(0, SimpleCommand(joints=q))
        cell.step_cycle()


def test_servo_meets_assumption_1() -> None:
    """The sealed PID tracks a time-varying set-point closely and a constant one exactly."""
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    q0 = arm.plant.q.copy()
    emax = servo_sinusoid_error(arm, 3.0)  # drives the PID's set-point directly
    assert np.all(emax < 0.005), emax  # < 0.3° at up to 1.6 rad/s (measured ≤ 0.1°)
    arm.motion.q_sp[:] = q0
    arm.motion.v_sp[:] = 0.0
    for _ in range(round(2.0 / arm.dt)):
        arm.step()
    assert np.abs(arm.plant.q - q0).max() < 1e-6


def test_holds_still_without_commands() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    p0 = arm.tcp_world().translation.copy()
    for _ in range(round(5.0 / cell.cycle_s)):
        cell.step_cycle()
    assert np.linalg.norm(arm.tcp_world().translation - p0) < 1e-5


@pytest.mark.parametrize(("speeds", "dead"), [(True, 0.0), (False, 0.0), (True, 0.016)])
def test_joint_ramp_lag(speeds: bool, dead: float) -> None:
    """Lag of a joint ramp: the 20 Hz filter (8 ms) with speed_ref, + 1/k (200 ms) without,
    + the EGM dead time ([sim.truth].egm_dead_time_s, ABB's 10–20 ms)."""
    over = {"sim": {"contact": {"kind": "none"}, "truth": {"egm_dead_time_s": dead}}}
    cell = make_cell(over, ideal=False)
    arm = cell.arms[0]
    q0 = arm.plant.q.copy()
    w = np.full(6, 0.1)
    lags = []
    for _ in range(round(3.5 / cell.cycle_s)):
        t = cell.t
        qd = q0 + w * max(0.0, t - 0.6)
        sp = w if speeds and t >= 0.6 else None
        cell.accept(0, SimpleCommand(joints=qd, joint_speeds=sp))
        cell.step_cycle()
        if cell.t > 2.5:
            lags.append((q0 + w * (cell.t - 0.6) - arm.plant.q) / w)
    lag = float(np.mean(lags))
    expected = 1 / (2 * math.pi * 20) + (0.0 if speeds else 1 / 5.0) + dead
    assert lag == pytest.approx(expected, abs=0.004)


def test_deformable_press_gives_k_times_depth() -> None:
    k_f = 5000.0
    cell = make_cell({"sim": {"contact": {"kind": "deformable", "stiffness": k_f}}})
    arm = cell.arms[0]
    free = np.mean([arm.feedback().measured_force for _ in range(200)], axis=0)
    q = surface_target(arm, cell, 0.001)
    press(cell, q, 5.0)
    f = arm.contact_force
    n_base = arm.contact.normal if arm.contact else np.zeros(3)
    assert float(np.linalg.norm(f)) == pytest.approx(k_f * 0.001, rel=0.01)
    assert float(f @ n_base) > 0.99 * np.linalg.norm(f)  # along +n: the surface pushes back
    # the F/T sensor sees the same force (environment on tool) after removing weight + bias
    reading = np.mean([arm.feedback().measured_force for _ in range(200)], axis=0) - free
    r0 = arm.tcp_world().rotation  # = tool0 axes (tcp_rpy = 0, base = world)
    assert np.allclose(reading[:3], r0.T @ f, atol=0.05)
    assert arm.motors_on


def test_rigid_press_integral_raises_force_then_supervision_stops() -> None:
    cell = make_cell()  # exp1: rigid plane 1e5 N/m, collision at 150 N
    arm = cell.arms[0]
    q = surface_target(arm, cell, 0.001)
    press(cell, q, 4.0)
    assert float(np.linalg.norm(arm.contact_force)) == pytest.approx(100.0, rel=0.02)
    assert arm.motors_on
    q = surface_target(arm, cell, 0.003)
    forces = []
    for _ in range(round(3.0 / cell.cycle_s)):
        cell.accept(0, SimpleCommand(joints=q))
        cell.step_cycle()
        forces.append(float(np.linalg.norm(arm.contact_force)))
    assert not arm.motors_on
    assert arm.collision and arm.stop_reason == "collision_force"
    assert arm.motion.mci == Mci.ERROR
    assert 150.0 <= arm.max_contact_force < 200.0
    fb = arm.feedback()
    assert fb.collision and not fb.motors_on


def test_contact_damping_resists_the_normal_speed() -> None:
    """Kelvin–Voigt by hand: F_n = k δ − c v_n (v_n < 0 going in), clamped at 0.

    Plane z = 0 with n = +z, tip radius r = 5 mm, tool z straight down: the sphere's centre is
    p_tcp + r n, so the gap is p_tcp,z and p_tcp = (0, 0, −1 mm) is δ = 1 mm.
    k = 1e5 N/m, c = 8 ms · k = 800 N s/m (the default DAMPING_TIME_S):
      pressing in at 50 mm/s:  F = 1e5·1e-3 + 800·0.05 = 100 + 40 = 140 N
      at rest:                 F = 100 N
      pulling out at 50 mm/s:  F = 100 − 40 = 60 N
      pulling out at 0.2 m/s:  100 − 160 < 0 → no force (a contact never pulls)
    """
    contact = PlaneContact(
        np.zeros(3), np.array([0.0, 0.0, 1.0]), ContactConfig(kind="rigid"), tip_radius=0.005
    )
    tcp, z_tool, flange = np.array([0.0, 0.0, -1e-3]), np.array([0.0, 0.0, -1.0]), np.zeros(3)
    assert contact.gap(tcp, z_tool) == pytest.approx(-1e-3)

    def normal_force(v_n: float) -> float:
        result = contact.force(tcp, z_tool, flange, np.array([0.0, 0.0, v_n]), np.zeros(3))
        return 0.0 if result is None else float(result[0][2])

    assert normal_force(-0.05) == pytest.approx(140.0)
    assert normal_force(0.0) == pytest.approx(100.0)
    assert normal_force(0.05) == pytest.approx(60.0)
    assert normal_force(0.2) == 0.0


@functools.cache
def _impact(hz: int) -> tuple[float, bool, float]:
    """Hit the rigid plane fast, then press 2 mm deep: (peak force N, motors on, final force N).

    The collision force limit is lifted to 1e4 N so the peak is seen whole; the 300 N m joint
    torque limit stays. Cached: the stability and the rate-agreement tests share the runs."""
    cell = make_cell({"sim": {"physics_hz": hz, "supervision": {"collision_force_n": 1e4}}})
    arm = cell.arms[0]
    q = surface_target(arm, cell, 0.002)
    q_far = arm.plant.q + 5.0 * (q - arm.plant.q)  # way below: the speed law saturates
    dq = (q - arm.plant.q) / 0.5
    for _ in range(round(1.5 / cell.cycle_s)):  # touches down at ≈ 0.23 m/s along −n
        cell.accept(0, SimpleCommand(joints=q_far, joint_speeds=dq))
        cell.step_cycle()
        assert np.all(np.isfinite(arm.plant.q))
        if arm.max_contact_force > 0:
            break
    for _ in range(round(0.3 / cell.cycle_s)):
        cell.accept(0, SimpleCommand(joints=q))
        cell.step_cycle()
    assert np.all(np.isfinite(arm.plant.v))
    return arm.max_contact_force, arm.motors_on, float(np.linalg.norm(arm.contact_force))


@pytest.mark.parametrize("hz", [1000, 4000])
def test_fast_impact_is_stable(hz: int) -> None:
    """The symplectic step with implicit joint damping stays bounded at 1 and 4 kHz.

    Bounds: the press ends 2 mm deep, k δ = 1e5 · 0.002 = 200 N (≈ 211 N measured 0.3 s after
    touch-down, the servo still pushing), and the peak cannot be below that. Measured peak:
    320 N at 1 kHz, 316 N at 4 kHz; the upper bound 385 N is that +20 %. With the contact's
    damping sign flipped (energy pumped in on the way down) the peak is 461 N and the joint
    torque supervision stops the arm, which a damped touch at this speed does not trigger."""
    peak, motors_on, final = _impact(hz)
    assert final == pytest.approx(200.0, rel=0.1)  # still settling: 211 N measured
    assert final < peak < 385.0
    assert motors_on


def test_impact_agrees_between_physics_rates() -> None:
    """1 kHz against 4 kHz: measured 320.4 N and 315.8 N (1.5 % apart); bound 5 %."""
    assert _impact(1000)[0] == pytest.approx(_impact(4000)[0], rel=0.05)


def test_tool_weight_follows_orientation() -> None:
    cell = make_cell({"sim": {"contact": {"kind": "none"}, "ft": {"bias": [0.0] * 6}}})
    arm = cell.arms[0]
    reads = np.array([arm.feedback().measured_force for _ in range(400)])
    mean, std = reads.mean(axis=0), reads.std(axis=0)
    assert np.linalg.norm(mean[:3]) == pytest.approx(9.81, abs=0.02)
    r0 = arm.tcp_world().rotation  # = tool0 axes (tcp_rpy = 0, base = world)
    assert np.allclose(r0 @ mean[:3], [0.0, 0.0, -9.81], atol=0.02)  # weight points down
    assert std[:3] == pytest.approx([0.05] * 3, rel=0.2)
    assert std[3:] == pytest.approx([0.002] * 3, rel=0.2)


def test_same_seed_same_run_other_seed_differs() -> None:
    def run(seed: int) -> np.ndarray:
        cell = make_cell(seed=seed)
        out = []
        for _ in range(50):
            cell.step_cycle()
            out.append(cell.feedback(0).measured_force)
        return np.array(out)

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_comm_timeout_holds_then_restarts() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    restarted: list[int] = []
    for _ in range(round(0.9 / cell.cycle_s)):
        restarted += cell.step_cycle()
    assert arm.motion.mci == Mci.RUNNING
    for _ in range(round(0.2 / cell.cycle_s)):
        restarted += cell.step_cycle()
    assert arm.motion.mci == Mci.STOPPED  # type: ignore[comparison-overlap]
    assert arm.motion.reason == "comm_timeout"
    q_held = arm.plant.q.copy()
    cell.accept(0, SimpleCommand(joints=q_held + 0.1))  # ignored: the session is over
    for _ in range(round(0.5 / cell.cycle_s)):
        restarted += cell.step_cycle()
    assert np.abs(arm.plant.q - q_held).max() < 1e-6
    assert restarted == []
    for _ in range(round(0.6 / cell.cycle_s)):
        restarted += cell.step_cycle()
    assert restarted == [0] and arm.motion.mci == Mci.RUNNING


def test_no_auto_restart() -> None:
    cell = make_cell({"sim": {"auto_restart": False, "contact": {"kind": "none"}}})
    for _ in range(round(4.0 / cell.cycle_s)):
        assert cell.step_cycle() == []
    assert cell.arms[0].motion.mci == Mci.STOPPED


def test_out_of_bounds_references_end_the_session() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    q = arm.plant.q.copy()
    bad = q.copy()
    bad[2] = 2.0  # axis 3 upper limit is 1.1345 rad
    cell.accept(0, SimpleCommand(joints=bad))
    cell.step_cycle()
    assert arm.motion.mci == Mci.ERROR
    assert arm.motion.reason == "joint_target_out_of_bounds"
    assert arm.motors_on  # a reference error is not a protective stop
    cell2 = make_cell(NO_CONTACT)
    cell2.accept(0, SimpleCommand(joints=q, joint_speeds=np.full(6, 10.0)))
    cell2.step_cycle()
    assert cell2.arms[0].motion.reason == "speed_reference_out_of_bounds"


def test_nan_and_wrong_size_are_ignored() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    q = arm.plant.q.copy()
    cell.accept(0, SimpleCommand(joints=np.full(6, np.nan)))
    cell.accept(0, SimpleCommand(joints=np.zeros(3)))
    cell.accept(0, SimpleCommand(position=np.array([np.inf, 0.0, 0.0])))
    for _ in range(100):
        cell.step_cycle()
    assert np.abs(arm.plant.q - q).max() < 1e-6
    assert arm.motion.rejected == {"non_finite": 2, "wrong_size": 1}


def test_joint_limit_supervision_is_a_protective_stop() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    arm.plant.q[0] = arm.plant.upper[0] + 0.05
    cell.step_cycle()
    assert not arm.motors_on and arm.stop_reason == "joint_position_limit"
    assert not arm.collision


def test_pose_mode_reaches_the_target() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    tcp = arm.tcp_world()
    goal = tcp.translation + np.array([0.01, -0.005, 0.02])
    fb = arm.feedback()
    for _ in range(round(2.5 / cell.cycle_s)):
        cell.accept(0, SimpleCommand(position=goal, quaternion=fb.tcp_quaternion))
        cell.step_cycle()
    now = arm.feedback()
    assert np.linalg.norm(now.tcp_position - goal) < 1e-5
    assert abs(abs(float(now.tcp_quaternion @ fb.tcp_quaternion)) - 1.0) < 1e-8
