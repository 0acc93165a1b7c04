"""Is the paper's exp-2/3 force law stable on the sim's pads? Three models of the 25 Hz loop.

    .venv/bin/python bench/bench_grasp_loop.py

K_p = 0.015 I, K_i = I read as mm/N and mm/(N s): k_p = 1.5e-5 m/N, k_i = 1e-3 m/(N s),
T = 40 ms. A contact of stiffness k_f (one pad, or a pad and the ball in series: each arm moves
half of the squeeze between two pads) is tried with

1. the robot in place at once (paper eq. 37, discretised): x_{n+1} contracts by
   |1 − k_i k_f T / (1 + k_p k_f)|;
2. the robot one outer step behind: z² + (a + b − 1) z − a, a = k_p k_f, b = k_i k_f T;
3. the sim's own motion layer: the held position target through the EGM guidance law
   (k = 5 1/s, no speed reference for the force correction), its 20 Hz filter and the 16 ms
   dead time, simulated at 1 kHz; a 10 N step of F_d, and the time the error takes to fall
   to 37 %.

Virtual time, a fraction of a second.
"""

from __future__ import annotations

import math

import numpy as np
from common import machine

KP, KI, T = 1.5e-5, 1e-3, 0.04


def motion_layer_loop(kf: float, seconds: float = 20.0) -> tuple[float, float]:
    """(time constant [s], final |error| / first) of the force error with the sim's EGM layer."""
    dt, k, fc, dead = 1e-3, 5.0, 20.0, 0.016
    alpha = 1.0 - math.exp(-2.0 * math.pi * fc * dt)
    x = ref = integ = cmd = 0.0
    queue = [0.0] * round(dead / dt)
    errors = []
    for i in range(round(seconds / dt)):
        if i % round(T / dt) == 0:
            e = 10.0 - kf * x
            integ += e * T
            cmd = KP * e + KI * integ
            errors.append(abs(e))
        queue.append(cmd)
        ref += alpha * (queue.pop(0) - ref)
        x += dt * k * (ref - x)
    err = np.array(errors)
    below = np.flatnonzero(err < 0.37 * err[0])
    tau = float(below[0] * T) if below.size else math.inf
    return tau, float(err[-25:].max() / err[0])


def main() -> int:
    print(f"machine: {machine()}")
    k_ball = 55.2e3 * math.pi * 0.239
    cases = [
        ("pad 5e3", 5e3),
        ("pad 1e4", 1e4),
        ("ball in series with the pad", 1.0 / (1.0 / 2e4 + 1.0 / k_ball)),
        ("pad 2e4 (the sim's)", 2e4),
        ("pad 2.9e4", 2.9e4),
        ("ball alone (41 kN/m)", k_ball),
        ("rigid grasp 1e5", 1e5),
        ("rigid grasp 2e5", 2e5),
    ]
    print(
        "k_f [N/m]  case                          1: factor   2: |poles|      3: tau, final/first"
    )
    for name, kf in cases:
        a, b = KP * kf, KI * kf * T
        factor = abs(1.0 - b / (1.0 + a))
        poles = np.abs(np.roots([1.0, a + b - 1.0, -a]))
        tau, ratio = motion_layer_loop(kf)
        verdict = "stable" if ratio < 1e-3 else "UNSTABLE"
        print(
            f"{kf:9.0f}  {name:28s}  {factor:8.3f}   {poles.max():5.2f}"
            f" {'ok' if poles.max() < 1 else 'UNSTABLE':8s}  {tau:5.2f} s, {ratio:.1e} {verdict}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
