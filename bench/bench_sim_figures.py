"""The sim's figures, in virtual time (no sockets): every number quoted in the sim's report.

    .venv/bin/python bench/bench_sim_figures.py [--plots DIR]

1. Free-space tracking of the sealed PID (Assumption 1) on a joint sinusoid, and of the whole
   closed controller (EGM pose mode, 250 Hz, speed feed-forward) on experiment 1's circle.
2. Lag of the EGM motion layer on a joint ramp, with and without speed references.
3. Position targets alone pressed 1 mm into a deformable contact vs the hand calculation.
4. Pressed into the rigid plane: force history, and the protective stop for a deeper target.
5. Integrator: a 54 mm/s impact on the rigid plane at 1, 2 and 4 kHz.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from forceplan.sim_robot.cell import Cell  # noqa: E402
from forceplan.sim_robot.motion import SimpleCommand  # noqa: E402
from forceplan.sim_robot.scenarios import make_cell, servo_sinusoid_error, surface_target  # noqa: E402

NO_CONTACT: dict[str, Any] = {"sim": {"contact": {"kind": "none"}}}


def servo_sinusoid() -> None:
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    q0 = arm.plant.q.copy()
    emax = servo_sinusoid_error(arm, 4.0)
    print("1a. sealed PID, q_sp = q0 + a sin(2π·0.5 t), a = [0.2 .. 0.5] rad (≤ 1.6 rad/s):")
    print(f"    max |e_p| per joint [deg]: {np.round(np.degrees(emax), 4).tolist()}")
    arm.motion.q_sp[:] = q0
    arm.motion.v_sp[:] = 0.0
    for _ in range(round(2.0 / arm.dt)):
        arm.step()
    print(f"    constant set-point after 2 s: max |e_p| = {np.abs(arm.plant.q - q0).max():.1e} rad")


def circle_pose_mode() -> None:
    """Experiment 1's circle, 25 mm above the plane (free space), streamed in pose mode."""
    cell = make_cell(NO_CONTACT)
    arm = cell.arms[0]
    a = math.radians(43.5)
    n = np.array([0.0, -math.sin(a), math.cos(a)])
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.array([0.0, math.cos(a), math.sin(a)])
    centre = np.array([0.90, 0.0, 0.50]) + 0.025 * n
    quat = arm.feedback().tcp_quaternion
    r, period = 0.040, 60.0
    w = 2 * math.pi / period

    def x0(t: float) -> tuple[np.ndarray, np.ndarray]:
        p = centre + r * (math.cos(w * t) * e2 + math.sin(w * t) * e1)
        v = r * w * (-math.sin(w * t) * e2 + math.cos(w * t) * e1)
        return p, v

    errs, errs_lag = [], []
    lag = 1 / (2 * math.pi * 20)
    while cell.t < 20.0:
        p, v = x0(cell.t + cell.cycle_s)
        cell.accept(
            0, SimpleCommand(position=p, quaternion=quat, cartesian_speeds=np.r_[v, 0, 0, 0])
        )
        cell.step_cycle()
        if cell.t > 2.0:
            tcp = arm.tcp_world().translation
            errs.append(np.linalg.norm(tcp - x0(cell.t)[0]))
            errs_lag.append(np.linalg.norm(tcp - x0(cell.t - lag)[0]))
    e = np.array(errs) * 1e3
    el = np.array(errs_lag) * 1e3
    print("1b. closed controller, exp1 circle (r 40 mm, T 60 s) in pose mode, 250 Hz targets:")
    print(f"    |x - x_d|: RMS {np.sqrt(np.mean(e**2)):.4f} mm, max {e.max():.4f} mm;")
    print(f"    against x_d delayed by the 8 ms filter: max {el.max():.5f} mm")


def ramp_lag() -> None:
    for speeds in (True, False):
        cell = make_cell(NO_CONTACT)
        arm = cell.arms[0]
        q0 = arm.plant.q.copy()
        w = np.full(6, 0.1)
        lags = []
        for _ in range(round(3.5 / cell.cycle_s)):
            t = cell.t
            sp = w if speeds and t >= 0.6 else None
            cell.accept(0, SimpleCommand(joints=q0 + w * max(0.0, t - 0.6), joint_speeds=sp))
            cell.step_cycle()
            if cell.t > 2.5:
                lags.append((q0 + w * (cell.t - 0.6) - arm.plant.q) / w)
        what = "with speed_ref" if speeds else "position only "
        print(f"2.  joint ramp 0.1 rad/s, {what}: lag {1e3 * float(np.mean(lags)):.2f} ms")


def press(cell: Cell, q: np.ndarray, seconds: float) -> list[tuple[float, float]]:
    arm = cell.arms[0]
    out = []
    for _ in range(round(seconds / cell.cycle_s)):
        cell.accept(0, SimpleCommand(joints=q))
        cell.step_cycle()
        out.append((cell.t, float(np.linalg.norm(arm.contact_force))))
        if not arm.motors_on and not hasattr(arm, "t_stop"):
            arm.t_stop = cell.t  # type: ignore[attr-defined]
    return out


def deformable() -> list[tuple[float, float]]:
    hist: list[tuple[float, float]] = []
    for k_f, depth in ((5000.0, 0.001), (2000.0, 0.002), (20000.0, 0.001)):
        cell = make_cell({"sim": {"contact": {"kind": "deformable", "stiffness": k_f}}})
        arm = cell.arms[0]
        free = np.mean([arm.feedback().measured_force for _ in range(200)], axis=0)
        h = press(cell, surface_target(arm, cell, depth), 6.0)
        if not hist:
            hist = h
        reading = np.mean([arm.feedback().measured_force for _ in range(200)], axis=0) - free
        print(
            f"3.  deformable K_f = {k_f:.0f} N/m, target {1e3 * depth:.0f} mm deep: contact force"
            f" {h[-1][1]:.4f} N, F/T reading (minus weight and bias)"
            f" {np.linalg.norm(reading[:3]):.3f} N; hand calc K_f·δ = {k_f * depth:.4f} N"
        )
    return hist


def rigid() -> list[tuple[float, float]]:
    cell = make_cell()
    arm = cell.arms[0]
    h = press(cell, surface_target(arm, cell, 0.001), 5.0)
    t_c = next(t for t, f in h if f > 0)
    marks = {0.1: 0.0, 0.25: 0.0, 0.5: 0.0, 1.0: 0.0, 2.0: 0.0, 4.0: 0.0}
    for dt in marks:
        marks[dt] = next((f for t, f in h if t >= t_c + dt), h[-1][1])
    print("4a. rigid plane (k = 1e5 N/m), joint target 1 mm inside: |F| after first contact:")
    print("    " + ", ".join(f"{dt:g} s: {f:.1f} N" for dt, f in marks.items()))
    print(
        "    -> rises with the EGM layer's 1/k = 0.2 s; the PID's integral removes the last"
        " position error: F -> k·δ = 100 N, held below the 150 N collision threshold"
    )
    cell = make_cell()
    arm = cell.arms[0]
    h3 = press(cell, surface_target(arm, cell, 0.003), 4.0)
    t_c3 = next(t for t, f in h3 if f > 0)
    stop_t = getattr(arm, "t_stop", float("nan"))
    print(
        f"4b. target 3 mm inside: contact at t = {t_c3:.3f} s, protective stop"
        f" ({arm.stop_reason}, motors {'on' if arm.motors_on else 'off'},"
        f" MCI {arm.motion.mci.name}, collision {arm.collision}) at {arm.max_contact_force:.1f} N"
        f" (threshold 150 N), t = {stop_t:.3f} s ({stop_t - t_c3:.3f} s after contact)"
    )
    return h3


def impact() -> None:
    res = []
    for hz in (1000, 2000, 4000):
        cell = make_cell({"sim": {"physics_hz": hz, "supervision": {"collision_force_n": 1e4}}})
        arm = cell.arms[0]
        q = surface_target(arm, cell, 0.002)
        q_far = arm.plant.q + 5.0 * (q - arm.plant.q)
        dq = (q - arm.plant.q) / 0.5
        for _ in range(round(1.5 / cell.cycle_s)):
            cell.accept(0, SimpleCommand(joints=q_far, joint_speeds=dq))
            cell.step_cycle()
            if arm.max_contact_force > 0:
                break
        for _ in range(round(0.3 / cell.cycle_s)):
            cell.accept(0, SimpleCommand(joints=q))
            cell.step_cycle()
        res.append(
            f"{hz} Hz: peak {arm.max_contact_force:.1f} N,"
            f" then {np.linalg.norm(arm.contact_force):.1f} N"
        )
    print("5.  impact on the rigid plane at ~50 mm/s: " + "; ".join(res))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plots", type=Path, default=None, help="folder for PNG figures")
    args = ap.parse_args()
    import logging

    logging.disable(logging.WARNING)
    servo_sinusoid()
    circle_pose_mode()
    ramp_lag()
    hd = deformable()
    hr = rigid()
    impact()
    k_i, k_p, k_f = 0.03e-3, 0.0002e-3, 1e5
    print(
        f"6.  paper gains in mm/N with k_f = 1e5 N/m: eq. 37 rate k_i k_f/(1 + k_p k_f) ="
        f" {k_i * k_f / (1 + k_p * k_f):.2f} 1/s (tau {1 / (k_i * k_f / (1 + k_p * k_f)):.2f} s);"
        f" in m/N: {0.03 * k_f / (1 + 0.0002 * k_f):.0f} 1/s (unstable at 25 Hz)"
    )
    if args.plots is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        args.plots.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
        ax[0].plot(*zip(*hd, strict=True))
        ax[0].axhline(5.0, ls="--", c="k", lw=0.8)
        ax[0].set(title="deformable, K_f 5000 N/m, 1 mm", xlabel="t [s]", ylabel="|F| [N]")
        ax[1].plot(*zip(*hr, strict=True))
        ax[1].axhline(150.0, ls="--", c="r", lw=0.8)
        ax[1].set(title="rigid 1e5 N/m, 3 mm: protective stop", xlabel="t [s]")
        fig.tight_layout()
        fig.savefig(args.plots / "sim_press.png", dpi=120)
        print(f"plot: {args.plots / 'sim_press.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
