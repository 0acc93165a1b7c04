"""The daemon's loop and its ControlApi over an in-memory link (no sockets, robot time)."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.config import ExperimentConfig
from forceplan.service.core.cycle import ArmCycle
from forceplan.service.core.robot import ArmTarget, LinkEvent, RobotState
from forceplan.service.core.supervisor import State
from forceplan.service.remote.control_api import CommandRejected
from forceplan.service.runtime.daemon import Daemon, DaemonOptions
from forceplan.service.runtime.links import register_link

from .fake_robot import FakeRobot
from .test_cycle import CONFIG, _config, _robot


class MemoryLink:
    """A link whose far end is a FakeRobot: each target moves it one robot cycle."""

    def __init__(self, robot: FakeRobot, mode: str) -> None:
        self.robot = robot
        self.mode = mode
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

    async def next_state(self, timeout: float | None) -> RobotState | None:
        await asyncio.sleep(0)
        return self.robot.state()

    def send(self, target: ArmTarget) -> bool:
        if self.mode == "pose":  # what a pose-mode robot does: its own IK on the pose half
            self.pose_targets += 1
            w, x, y, z = target.quaternion
            pose = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), np.asarray(target.position))
            solution = self.robot.controller.kinematics.ik(pose, self.robot.q)
            assert solution.ok, solution.reason
            target = ArmTarget(solution.q, None, target.position, target.quaternion, None)
        else:
            self.joint_targets += 1
        self.robot.apply(target)
        return True

    def take_events(self) -> list[LinkEvent]:
        return []

    def drops(self) -> dict[str, int]:
        return {}

    def arrival_time(self) -> float | None:
        return None


def _arm(daemon: Daemon) -> ArmCycle:
    arm = daemon.cell.arms["rob1"]
    assert isinstance(arm, ArmCycle)
    return arm


def _daemon(
    config: ExperimentConfig, tmp_path: Path, **options: object
) -> tuple[Daemon, MemoryLink]:
    robot = _robot(config)
    link = MemoryLink(robot, config.controller.command_mode)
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
    assert _arm(daemon).state is State.DONE


def test_outer_rate_from_the_command_line_is_validated(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must divide"):
        _daemon(_config(), tmp_path, outer_rate_hz=30.0)
    daemon, _ = _daemon(_config(), tmp_path, outer_rate_hz=250.0)
    assert _arm(daemon).divider == 1


def test_refused_commands_name_the_reason_and_change_nothing(tmp_path: Path) -> None:
    daemon, _ = _daemon(_config(), tmp_path)
    control = daemon.control
    arm = _arm(daemon)
    # The exp1 limit is 40 N with a 5 N margin; the contact threshold is 0.5 N.
    for newtons in (100.0, 40.0, 35.1, math.nan, math.inf, -1.0, -0.0, 1e-300, 0.5):
        with pytest.raises(CommandRejected, match="force setpoint"):
            control.set_force(newtons)
    assert arm.task.forces.override is None
    with pytest.raises(CommandRejected, match="not paused"):
        control.resume()
    with pytest.raises(CommandRejected, match="nothing to pause"):
        control.pause()
    broken = CONFIG.read_text().replace("radius = 0.040", "radius = -1.0")
    with pytest.raises(CommandRejected, match="radius"):
        control.load_task(broken)
    assert daemon.config.task.trajectory[0].radius == 0.04  # type: ignore[union-attr]
    arm.supervisor.go(State.FAULT, "test fault", 0.0)
    with pytest.raises(CommandRejected, match="faulted"):
        control.start_task()
    control.stop()  # acknowledges the fault
    assert arm.state is State.DONE
    control.start_task()
    control.set_force(35.0)
    assert arm.task.forces.override == 35.0


def test_a_loaded_task_cannot_lift_the_limits_and_never_starts_by_itself(tmp_path: Path) -> None:
    daemon, _ = _daemon(_config(), tmp_path)
    control = daemon.control
    text = CONFIG.read_text()
    lifted = text.replace("max_force = 40.0", "max_force = 10000.0")
    with pytest.raises(CommandRejected, match=r"\[safety\] is the daemon's own"):
        control.load_task(lifted)
    hard = text.replace("rise = 9.0", "rise = 199.0")  # F_d up to 200 N
    with pytest.raises(CommandRejected, match=r"task\.force"):
        control.load_task(hard)
    other_cell = text.replace('name = "cell1"', 'name = "cell9"')
    with pytest.raises(CommandRejected, match=r"\[cell\]"):
        control.load_task(other_cell)
    assert daemon.config.safety.max_force == 40.0
    faster = text.replace("duration = 60.0", "duration = 30.0")
    control.load_task(faster)
    assert daemon.config.task.duration == 30.0
    assert daemon.config.task.autostart is False  # loaded tasks wait for `start`
    assert daemon.config.safety.max_force == 40.0


def test_tare_is_refused_in_contact(tmp_path: Path) -> None:
    daemon, _ = _daemon(_config(), tmp_path)
    _arm(daemon).supervisor.go(State.TRACK, "test", 0.0)
    with pytest.raises(CommandRejected, match="contact"):
        daemon.control.tare()
