"""sim_robot's zenoh robot side against the service's zenoh link (no physics)."""

from __future__ import annotations

import asyncio
import select

import numpy as np
import pytest

from forceplan.service.core.robot import ArmTarget
from forceplan.service.runtime.links import LinkSettings, make_link
from forceplan.sim_robot.arm import ArmFeedback
from forceplan.sim_robot.config import load_config
from forceplan.sim_robot.motion import Mci
from forceplan.sim_robot.transport import Endpoint
from forceplan.sim_robot.zenoh_robot import ZenohRobotTransport
from tests.integration.zenoh_procs import ROOT, free_port

pytestmark = pytest.mark.integration


def _arm_feedback(q: float) -> ArmFeedback:
    return ArmFeedback(
        joints=np.full(6, q), joint_speeds=np.zeros(6), tcp_position=np.array([0.9, 0.0, 0.5]),
        tcp_quaternion=np.array([1.0, 0, 0, 0]), planned_joints=np.full(6, q),
        planned_position=np.array([0.9, 0.0, 0.5]), planned_quaternion=np.array([1.0, 0, 0, 0]),
        measured_force=np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0]), motors_on=True,
        mci=Mci.RUNNING, collision=False, converged=True,
    )  # fmt: skip


async def test_sim_zenoh_transport_talks_to_the_zenoh_link() -> None:
    cfg, _ = load_config(ROOT / "configs" / "exp1_rigid_circle.toml")
    arm = cfg.cell.arms[0].name
    port = free_port()
    link = make_link("zenoh", LinkSettings(cfg.cell.name, arm, "127.0.0.1", port))
    await link.open()
    robot = ZenohRobotTransport(cfg, [Endpoint("127.0.0.1", port)])
    try:
        feedback = None
        for k in range(500):
            robot.send(0, _arm_feedback(0.1), k * 0.004, 10.0)
            feedback = await link.next_state(0.01)
            if feedback is not None:
                break
        assert feedback is not None and feedback.wrench is not None
        assert feedback.wrench[2] == -5.0
        command = None
        for _ in range(100):
            assert link.send(
                ArmTarget(np.full(6, 0.2), None, np.zeros(3), np.array([1.0, 0, 0, 0]), None)
            )
            fds = robot.fileno_list()
            ready: tuple[list[int], list[int], list[int]] = await asyncio.to_thread(
                select.select, fds, [], [], 0.05
            )
            got = robot.poll(0.0)
            if ready[0] and got.commands[0] is not None:
                command = got.commands[0]
                break
        assert command is not None and command.joints is not None
        np.testing.assert_allclose(command.joints, 0.2)
        assert robot.drops == {}
        assert any("zenoh" in line for line in robot.describe())
    finally:
        robot.close()
        robot.close()
        await link.close()


def _joint_target(angle: float) -> ArmTarget:
    return ArmTarget(np.full(6, angle), None, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), None)
