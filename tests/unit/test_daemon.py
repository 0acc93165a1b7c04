"""The daemon's loop and its ControlApi over an in-memory link (no sockets, robot time)."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.config import ExperimentConfig
from forceplan.service.core.supervisor import State
from forceplan.service.remote.control_api import CommandRejected
from forceplan.service.runtime.daemon import Daemon, DaemonOptions
from forceplan.service.runtime.links import FloatArray, register_link

from .fake_robot import CYCLE_S, FakeRobot
from .test_cycle import CONFIG, _config, _robot


class MemoryLink:
    """A link whose far end is a FakeRobot: each target moves it one robot cycle."""

    def __init__(self, robot: FakeRobot) -> None:
        self.robot = robot
        self.joint_targets = 0
        self.pose_targets = 0
        self._pending = True

    @property
    def name(self) -> str:
        return "memory://rob1"

    async def open(self) -> None:
        pass

    async def close(self) -> None:
        pass

    async def next_feedback(self, timeout: float | None) -> RobotFeedback | None:
        await asyncio.sleep(0)
        return self.robot.feedback()

    def _advance(self, joints: FloatArray) -> bool:
        robot = self.robot
        robot.q = robot.q + (joints - robot.q) * (CYCLE_S / robot.lag_s)
        robot.cycle += 1
        return True

    def send_joint_target(self, joints: FloatArray, joint_speeds: FloatArray | None) -> bool:
        self.joint_targets += 1
        return self._advance(joints)

    def send_pose_target(
        self, position: FloatArray, quaternion: FloatArray, cartesian_speeds: FloatArray | None
    ) -> bool:
        self.pose_targets += 1
        w, x, y, z = quaternion
        target = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), np.asarray(position))
        solution = self.robot.controller.kinematics.ik(target, self.robot.q)
        assert solution.ok, solution.reason
        return self._advance(solution.q)

    def drops(self) -> dict[str, int]:
        return {}

    def arrival_time(self) -> float | None:
        return None


def _daemon(
    config: ExperimentConfig, tmp_path: Path, **options: object
) -> tuple[Daemon, MemoryLink]:
    robot = _robot(config)
    link = MemoryLink(robot)
    register_link("memory", lambda _settings: link)
    opts = DaemonOptions(out_dir=tmp_path, transport="memory", **options)  # type: ignore[arg-type]
    return Daemon(config, opts), link


def test_daemon_runs_the_task_to_done_and_records_every_cycle(tmp_path: Path) -> None:
    daemon, link = _daemon(_config(duration=3.0), tmp_path, exit_when_done=True)
    assert asyncio.run(daemon.run()) == 0
    assert link.joint_targets > 0 and link.pose_targets == 0
    recording = read_recording(tmp_path / "run.mcap")
    assert recording.complete
    assert len(recording.cycles["rob1"].t) == link.joint_targets  # one record per step
    assert [event.kind for event in recording.events] == [
        "idle->approach",
        "approach->contact",
        "contact->track",
        "track->retract",
        "retract->done",
    ]
    assert recording.meta["experiment"] == "exp1"


def test_pose_mode_streams_pose_targets(tmp_path: Path) -> None:
    config = _config(duration=2.0)
    controller = config.controller.model_copy(update={"command_mode": "pose"})
    daemon, link = _daemon(
        config.model_copy(update={"controller": controller}), tmp_path, exit_when_done=True
    )
    assert asyncio.run(daemon.run()) == 0
    assert link.pose_targets > 0 and link.joint_targets == 0
    assert daemon.controllers["rob1"].supervisor.state is State.DONE


def test_outer_rate_from_the_command_line_is_validated(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must divide"):
        _daemon(_config(), tmp_path, outer_rate_hz=30.0)
    daemon, _ = _daemon(_config(), tmp_path, outer_rate_hz=250.0)
    assert daemon.controllers["rob1"].divider == 1


def test_refused_commands_name_the_reason_and_change_nothing(tmp_path: Path) -> None:
    daemon, _ = _daemon(_config(), tmp_path)
    controller = daemon.controllers["rob1"]
    for newtons, reason in ((100.0, "above the 40 N limit"), (math.nan, "finite"), (-1.0, ">= 0")):
        with pytest.raises(CommandRejected, match=reason):
            daemon.set_force(newtons)
    assert controller.forces.override is None
    with pytest.raises(CommandRejected, match="not paused"):
        daemon.resume()
    with pytest.raises(CommandRejected, match="nothing to pause"):
        daemon.pause()
    broken = CONFIG.read_text().replace("radius = 0.040", "radius = -1.0")
    with pytest.raises(CommandRejected, match="radius"):
        daemon.load_task(broken)
    assert daemon.config.task.trajectory[0].radius == 0.04  # type: ignore[union-attr]
    controller.supervisor.go(State.FAULT, "test fault", 0.0)
    with pytest.raises(CommandRejected, match="faulted"):
        daemon.start_task()
    daemon.stop()  # acknowledges the fault
    assert controller.supervisor.state is State.DONE
    daemon.start_task()
    daemon.set_force(12.0)
    assert controller.forces.override == 12.0


def test_tare_is_refused_in_contact(tmp_path: Path) -> None:
    daemon, _ = _daemon(_config(), tmp_path)
    daemon.controllers["rob1"].supervisor.go(State.TRACK, "test", 0.0)
    with pytest.raises(CommandRejected, match="contact"):
        daemon.tare()
