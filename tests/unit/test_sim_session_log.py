"""The sim's log with no sensor answering: the time-out/restart cycle once, then a summary."""

from __future__ import annotations

import logging

import pytest

from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.config import load_config
from forceplan.sim_robot.motion import Mci, SimpleCommand
from forceplan.sim_robot.scenarios import ROOT
from forceplan.sim_robot.session_log import SessionLog

EXP1 = ROOT / "configs" / "exp1_rigid_circle.toml"


def _lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records]


def test_the_idle_cycle_is_told_once_then_summarised(caplog: pytest.LogCaptureFixture) -> None:
    log = SessionLog(logging.getLogger("test.sim"), "rob1", period_s=30.0)
    with caplog.at_level(logging.WARNING, logger="test.sim"):
        for k in range(40):  # 80 s of a session timing out at 1 s and restarting 1 s later
            log.change(2.0 * k + 1.0, "STOPPED", True, "comm_timeout", answered=False)
            log.change(2.0 * k + 2.0, "RUNNING", True, "", answered=False)
        log.answered(81.0)
    lines = _lines(caplog)
    assert lines[:3] == [
        "t=1.000 rob1: MCI STOPPED, motors on (comm_timeout)",
        "t=2.000 rob1: MCI RUNNING, motors on (new session)",
        "t=2.000 rob1: no sensor is answering; sessions will keep timing out and restarting "
        "(summarised every 30 s)",
    ]
    summaries = [line for line in lines if "still no sensor" in line]
    assert len(summaries) == 3  # at 33 s, 63 s, and when the sensor answers
    assert summaries[0] == (
        "t=33.000 rob1: still no sensor: 16 more sessions timed out in the last 31 s"
    )
    assert lines[-1] == "t=81.000 rob1: sensor answering"
    assert len(lines) == 7


def test_a_real_disconnect_and_a_stop_are_always_told(caplog: pytest.LogCaptureFixture) -> None:
    log = SessionLog(logging.getLogger("test.sim"), "rob1")
    with caplog.at_level(logging.WARNING, logger="test.sim"):
        log.change(1.0, "STOPPED", True, "comm_timeout", answered=False)
        log.change(2.0, "RUNNING", True, "", answered=False)
        log.answered(2.5)
        log.change(9.0, "STOPPED", True, "comm_timeout", answered=True)  # the daemon went away
        log.change(10.0, "RUNNING", True, "", answered=False)
        log.change(11.0, "ERROR", False, "collision_force", answered=True)
    lines = _lines(caplog)
    assert "t=9.000 rob1: MCI STOPPED, motors on (comm_timeout)" in lines
    assert "t=10.000 rob1: MCI RUNNING, motors on (new session)" in lines
    assert lines[-1] == "t=11.000 rob1: MCI ERROR, motors off (collision_force)"


def test_a_cell_with_no_sensor_logs_a_few_lines(caplog: pytest.LogCaptureFixture) -> None:
    cfg, urdf = load_config(EXP1)
    cell = Cell(cfg, str(urdf))
    with caplog.at_level(logging.WARNING, logger="sim_robot"):
        for _ in range(2500):  # 10 s: five time-outs and restarts
            cell.step_cycle()
        while cell.arms[0].motion.mci != Mci.RUNNING:
            cell.step_cycle()
        cell.accept(0, SimpleCommand(joints=cell.arms[0].plant.q.copy()))
        cell.step_cycle()
    lines = _lines(caplog)
    # stopped, restarted, "no sensor is answering", the summary of the rest, answering
    assert len(lines) == 5, lines
    assert "still no sensor: 4 more sessions timed out" in lines[-2]
    assert lines[-1].endswith("rob1: sensor answering")
