"""Load identification as a command of the cell, against the in-memory robot: its tool really
weighs 1.3 kg with the centre of mass 30 mm off the configured 1.0 kg at (0, 0, 80) mm."""

from __future__ import annotations

import asyncio
import json
import math
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from forceplan.adapters.cellfile import ToolConfig
from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.config import ExperimentConfig
from forceplan.service.core.cycle import ArmCycle, CellController, CommandRefused
from forceplan.service.core.identify import DEFAULT_TILT
from forceplan.service.core.supervisor import State
from forceplan.service.runtime.daemon import Daemon, DaemonOptions
from forceplan.service.runtime.links import register_link

from .fake_robot import FakeRobot
from .test_cycle import CONFIG, _config
from .test_daemon import MemoryLink, _arm

TRUE_MASS = 1.3
TRUE_COM = np.array([0.018, -0.024, 0.08])  # 30 mm off the configured (0, 0, 0.08) m
BIAS = np.array([0.3, -0.2, 0.5, 0.01, -0.01, 0.005])


def _idle_config(duration: float = 4.0) -> ExperimentConfig:
    config = _config(duration)
    task = config.surface_task.model_copy(update={"autostart": False})
    return config.model_copy(update={"task": task})


def _cell(
    config: ExperimentConfig | None = None, **robot: object
) -> tuple[CellController, FakeRobot]:
    cell = CellController(config or _idle_config())
    arm = cell.arms["rob1"]
    task = arm.task
    start = task.start_point + task.normal * 0.03
    seed = np.radians([-11.6, 21.2, 31.6, 50.9, 60.4, 132.9])
    solution = arm.kinematics.ik(pin.SE3(task.R_task, start), seed)
    assert solution.ok
    defaults: dict[str, object] = {"tool_mass": TRUE_MASS, "tool_com": TRUE_COM, "bias": BIAS}
    kwargs = {**defaults, **robot}
    return cell, FakeRobot(arm, solution.q, **kwargs)  # type: ignore[arg-type]  # (as test_cycle)


def _state(arm: ArmCycle) -> State:
    return arm.state  # (a call: mypy would keep the state narrowed between steps)


def _until(robot: FakeRobot, done: Callable[[], bool], seconds: float) -> None:
    """Step the robot until `done()` or `seconds` of robot time."""
    for _ in range(round(seconds / 0.004)):
        robot.step()
        if done():
            return


def test_identification_recovers_the_true_tool_and_the_force_reads_zero_after() -> None:
    cell, robot = _cell(force_noise=0.05)
    arm = cell.arms["rob1"]
    robot.run(0.2)
    x_start = arm.kinematics.tcp_pose(robot.q).translation.copy()
    before = np.linalg.norm(robot.run(0.1)[-1].f)
    assert before > 1.0  # the configured tool and no tare: 3 N of tool and bias left
    cell.identify_load()
    _until(robot, lambda: arm.state is State.IDENTIFY, 1.0)
    assert arm.state is State.IDENTIFY
    tcp_offsets = []
    for _ in range(round(60.0 / 0.004)):
        record = robot.step().record
        tcp_offsets.append(float(np.linalg.norm(record.x - x_start)))
        if arm.state is not State.IDENTIFY:
            break
    assert _state(arm) is State.IDLE, arm.supervisor.fault_reason  # back where it was
    results = cell.take_load_results()
    assert len(results) == 1 and cell.take_load_results() == []
    result = results[0]
    assert result.arm == "rob1" and result.tilt == DEFAULT_TILT
    assert result.fit.mass == pytest.approx(TRUE_MASS, rel=0.01)
    assert np.linalg.norm(result.fit.com - TRUE_COM) < 1e-3
    np.testing.assert_allclose(result.fit.bias, BIAS, atol=0.02)
    assert result.fit.samples == 7 and result.fit.condition < 10.0
    assert result.check_before > 1.0 and result.check_after < 0.03  # the noise: 0.05 N std
    assert max(tcp_offsets) < 0.002  # the tool turned about its TCP
    wrench = arm.sensing.wrench
    assert wrench.tool.mass == result.fit.mass  # the processing uses it from now on
    np.testing.assert_allclose(wrench.bias, result.fit.bias)
    after = robot.run(0.5)
    assert max(float(np.linalg.norm(o.f)) for o in after[-25:]) < 0.1  # 30 Hz filtered noise
    transitions = arm.supervisor.take_transitions()
    assert [(tr.source, tr.target) for tr in transitions] == [
        (State.IDLE, State.IDENTIFY),
        (State.IDENTIFY, State.IDLE),
    ]
    assert transitions[-1].reason.startswith("load identified: 1.30")


def test_the_task_runs_with_the_identified_load() -> None:
    cell, robot = _cell()
    arm = cell.arms["rob1"]
    robot.run(0.1)
    cell.identify_load(math.radians(25.0))
    _until(robot, lambda: bool(arm.task.new_loads), 60.0)
    assert arm.task.load is not None and arm.task.load.tilt == math.radians(25.0)
    cell.start()
    outputs = robot.run(20.0)
    assert arm.state is State.DONE, arm.supervisor.fault_reason
    track = [o for o in outputs if o.state is State.TRACK]
    late = [o for o in track if o.t > track[0].t + 2.0]
    assert np.max(np.abs([o.e_f[2] for o in late])) < 0.5


def test_refusals_name_the_reason_and_change_nothing() -> None:
    cell, robot = _cell()
    arm = cell.arms["rob1"]
    for tilt in (0.0, math.radians(5.0), math.radians(80.0), math.nan, -0.5):
        with pytest.raises(CommandRefused, match="tilt must be between"):
            cell.identify_load(tilt)
    cell.start()
    robot.run(1.5)  # a task starts once the robot's session has been steady for 1 s
    assert arm.state is State.APPROACH
    with pytest.raises(CommandRefused, match="rob1 is approach: identify the load when idle"):
        cell.identify_load()
    arm.supervisor.go(State.FAULT, "test fault", robot.t)
    with pytest.raises(CommandRefused, match="faulted"):
        cell.identify_load()
    assert arm.task.load is None and arm.sensing.wrench.tool.mass == 1.0
    autostart, _ = _cell(_config())  # its start is taken at the first outer step
    with pytest.raises(CommandRefused, match="about to start"):
        autostart.identify_load()


def test_stop_drops_an_identification_under_way() -> None:
    cell, robot = _cell()
    arm = cell.arms["rob1"]
    cell.identify_load()
    with pytest.raises(CommandRefused, match=r"busy \(identify\)"):
        cell.start()  # accepted, not yet taken: the task cannot start behind it
    robot.run(3.0)
    assert arm.state is State.IDENTIFY
    with pytest.raises(CommandRefused, match=r"busy \(identify\)"):
        cell.start()
    cell.stop()
    robot.run(0.1)
    assert _state(arm) is State.DONE
    assert arm.task.load is None and cell.take_load_results() == []
    assert arm.sensing.wrench.tool.mass == 1.0  # nothing changed


def test_no_load_to_see_faults_and_changes_nothing() -> None:
    cell, robot = _cell(tool_mass=0.0)  # nothing on the sensor: the fit cannot find a mass
    arm = cell.arms["rob1"]
    cell.identify_load()
    _until(robot, lambda: arm.state is State.FAULT, 60.0)
    assert arm.state is State.FAULT
    reason = arm.supervisor.fault_reason or ""
    assert reason.startswith("load identification refused") and "no tool" in reason
    assert arm.task.load is None and cell.take_load_results() == []
    assert arm.sensing.wrench.tool.mass == 1.0 and not arm.sensing.wrench.is_tared
    with pytest.raises(CommandRefused, match="faulted"):
        cell.identify_load()
    cell.stop()  # acknowledged: may try again
    assert _state(arm) is State.DONE


def test_a_lost_force_signal_ends_the_identification_holding() -> None:
    cell, robot = _cell()
    arm = cell.arms["rob1"]
    cell.identify_load()
    robot.run(2.0)
    robot.force_valid = False
    robot.run(0.2)
    assert arm.state is State.FAULT
    assert "load identification: force signal lost" in (arm.supervisor.fault_reason or "")
    held = robot.q.copy()
    robot.run(0.5)
    assert np.abs(robot.q - held).max() < 1e-3  # holds where it was
    assert arm.task.load is None


def test_a_cooperative_cell_refuses() -> None:
    from forceplan.service.config import load_experiment
    from forceplan.service.core.cell import make_cell

    cell = make_cell(load_experiment(CONFIG.parent / "exp2_cooperative_insertion.toml"))
    with pytest.raises(CommandRefused, match="surface task"):
        cell.identify_load()


def test_the_daemon_records_reports_and_writes_the_load(tmp_path: Path) -> None:
    """Through the ControlApi of a daemon on the in-memory link: the result is in `status`,
    in the recording as an event, in load_ident.toml as a [cell.tool] to paste; a task
    loaded afterwards keeps the identified load."""
    config = _idle_config()
    _, robot = _cell(config)  # its controller only lends the kinematics; the daemon has its own
    link = MemoryLink(robot, config.controller.command_mode)
    register_link("memory", lambda _settings: link)
    daemon = Daemon(config, DaemonOptions(out_dir=tmp_path, transport="memory"))

    async def run() -> None:
        running = asyncio.create_task(daemon.run())
        while daemon.control.cycles < 10:
            await asyncio.sleep(0)
        assert daemon.control.status()["arms"]["rob1"]["load"] is None
        daemon.control.identify_load(math.radians(30.0))
        while not daemon.control.loads and not running.done():
            await asyncio.sleep(0)
        daemon.request_shutdown()
        assert await running == 0

    asyncio.run(run())
    load = daemon.control.status()["arms"]["rob1"]["load"]
    assert load["mass"] == pytest.approx(TRUE_MASS, rel=0.01)
    assert load["tilt"] == pytest.approx(math.radians(30.0))
    recording = read_recording(tmp_path / "run.mcap")
    events = {event.kind: event.detail for event in recording.events}
    assert "operator:identify_load" in events and "idle->identify" in events
    assert json.loads(events["load_identified"])["mass"] == load["mass"]
    text = (tmp_path / "load_ident.toml").read_text()
    assert "residual" in text  # the fit's figures, as comments
    tool = ToolConfig.model_validate(tomllib.loads(text)["cell"]["tool"])
    assert tool.mass == pytest.approx(TRUE_MASS, rel=0.01)
    assert np.linalg.norm(np.array(tool.com_xyz) - TRUE_COM) < 1e-3
    assert tool.tcp_xyz == config.cell.tool.tcp_xyz  # the rest as configured
    daemon.control.load_task(CONFIG.read_text())  # fresh arms: the load carries over
    assert _arm(daemon).sensing.wrench.tool.mass == load["mass"]
