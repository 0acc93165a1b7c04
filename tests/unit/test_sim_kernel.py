"""The fused controller map gives the same numbers as the per-module code."""

from __future__ import annotations

import math

import numpy as np

from forceplan.sim_robot.motion import SimpleCommand
from forceplan.sim_robot.scenarios import make_cell, surface_target


def _run(use_kernel: bool) -> tuple[np.ndarray, np.ndarray, int, int]:
    cell = make_cell({"sim": {"contact": {"kind": "deformable", "stiffness": 5000.0}}})
    arm = cell.arms[0]
    arm.use_kernel = use_kernel
    q0 = arm.plant.q.copy()
    q_press = surface_target(arm, cell, 0.001)
    qs = []
    for k in range(1500):  # 6 s: sinusoid in free space, then a press, then a fast move
        t = cell.t
        if t < 2.0:
            q = q0 + 0.02 * math.sin(2 * math.pi * t) * np.ones(6)
            dq = 0.02 * 2 * math.pi * math.cos(2 * math.pi * t) * np.ones(6)
            cmd = SimpleCommand(joints=q, joint_speeds=dq)
        elif t < 5.0:
            cmd = SimpleCommand(joints=q_press)
        else:
            cmd = SimpleCommand(joints=q0 + np.array([0.0, -0.6, 0.0, 0.0, 0.0, 0.0]))  # clamps
        cell.accept(0, cmd)
        cell.step_cycle()
        if k % 10 == 0:
            qs.append(arm.plant.q.copy())
    return np.array(qs), arm.contact_force, arm.kernel.fast_ticks, arm.kernel.slow_ticks


def test_kernel_matches_the_modules() -> None:
    q_fast, f_fast, fast, slow = _run(True)
    q_slow, f_slow, fast0, _ = _run(False)
    assert fast0 == 0
    assert fast > 3000 and slow > 10  # both paths were exercised (ramp-in, speed clamp)
    assert np.abs(q_fast - q_slow).max() < 1e-9
    assert np.allclose(f_fast, f_slow, atol=1e-6)
