"""A cell with two arms: one process, one feedback per arm per cycle, independent sessions."""

from __future__ import annotations

import numpy as np

from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.config import load_config
from forceplan.sim_robot.motion import Mci, SimpleCommand
from forceplan.sim_robot.scenarios import ROOT

TWO = ROOT / "configs" / "sim_two_arms.toml"


def test_two_arms_share_the_clock_and_keep_their_bases() -> None:
    cfg, urdf = load_config(TWO)
    cell = Cell(cfg, str(urdf))
    a, b = cell.arms
    pa, pb = a.tcp_world().translation, b.tcp_world().translation
    # same joints, bases 1.8 m apart and facing each other: mirror images about x = 0.9
    assert np.allclose([pa[0] + pb[0], pa[1] + pb[1], pa[2] - pb[2]], [1.8, 0.0, 0.0], atol=1e-9)
    qa0, qb0 = a.plant.q.copy(), b.plant.q.copy()
    goal = qa0 + np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(500):  # 2 s: arm 1 moves, arm 2 gets nothing and times out at 1 s
        cell.accept(0, SimpleCommand(joints=goal))
        cell.step_cycle()
    assert np.abs(a.plant.q - goal).max() < 1e-4
    assert np.abs(b.plant.q - qb0).max() < 1e-6
    assert a.motion.mci == Mci.RUNNING
    assert b.motion.mci == Mci.STOPPED and b.motion.reason == "comm_timeout"
    fa, fb = cell.feedback(0), cell.feedback(1)
    assert np.allclose(fb.tcp_position, pb, atol=1e-6)  # world frame (pose_frame = world)
    assert np.linalg.norm(fa.tcp_position - pa) > 0.01
