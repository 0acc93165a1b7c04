"""One `[cell]` model for both processes: the same file gets the same verdict from each."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w

from forceplan.adapters.cellfile import CellConfig, ConfigError, RobotAddress
from forceplan.service import config as daemon_config
from forceplan.sim_robot import config as sim_config

EXP1 = Path(__file__).resolve().parents[2] / "configs" / "exp1_rigid_circle.toml"


def _verdicts(mutate: Any) -> tuple[str | None, str | None]:
    """(daemon's error, sim's error) for the exp1 file after `mutate`; None = accepted."""
    raw = tomllib.loads(EXP1.read_text())
    raw = copy.deepcopy(raw)
    mutate(raw)
    text = tomli_w.dumps(raw)
    results: list[str | None] = []
    for check in (
        lambda: daemon_config.parse_experiment(text, EXP1),
        lambda: sim_config.parse_config(tomllib.loads(text), EXP1.parent, EXP1),
    ):
        try:
            check()
            results.append(None)
        except ConfigError as exc:
            results.append(str(exc))
    return results[0], results[1]


def test_both_processes_use_one_cell_model() -> None:
    daemon = daemon_config.load_experiment(EXP1)
    sim, _ = sim_config.load_config(EXP1)
    assert type(daemon.cell) is CellConfig
    assert type(sim.cell) is CellConfig
    assert daemon.cell == sim.cell


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda r: r["cell"]["tool"].update(colour="red"), "cell.tool.colour"),
        (lambda r: r["cell"]["tool"].update(mass=float("nan")), "cell.tool.mass"),
        (lambda r: r["cell"]["surface"].update(point=[0.9, float("inf"), 0.5]), "cell.surface"),
        (lambda r: r["cell"]["arms"][0].update(robot_address="robot.local"), "robot_address"),
        (lambda r: r["cell"].update(arms=[r["cell"]["arms"][0]] * 2), "unique"),
    ],
)
def test_a_broken_cell_is_refused_by_both_with_one_line(mutate: Any, field: str) -> None:
    daemon, sim = _verdicts(mutate)
    assert daemon is not None and sim is not None
    for message in (daemon, sim):
        assert field in message
        assert "\n" not in message


def test_non_finite_numbers_are_refused_in_each_process_own_tables() -> None:
    daemon, _ = _verdicts(lambda r: r["safety"].update(max_force=float("inf")))
    _, sim = _verdicts(lambda r: r["sim"]["ft"].update(bias=[float("nan"), 0, 0, 0, 0, 0]))
    assert daemon is not None and "safety.max_force" in daemon
    assert sim is not None and "sim.ft.bias" in sim


@pytest.mark.parametrize(
    ("text", "host", "port", "admitted"),
    [
        ("127.0.0.1", "127.0.0.1", 40000, True),
        ("127.0.0.1", "127.0.0.2", 40000, False),
        ("127.0.0.1:6000", "127.0.0.1", 6000, True),
        ("127.0.0.1:6000", "127.0.0.1", 6001, False),
        ("192.168.125.0/24", "192.168.125.1", 1, True),
        ("192.168.125.0/24", "192.168.126.1", 1, False),
        ("localhost", "127.0.0.1", 5, True),
        ("127.0.0.1", "not-an-ip", 5, False),
    ],
)
def test_robot_address(text: str, host: str, port: int, admitted: bool) -> None:
    assert RobotAddress(text).admits(host, port) is admitted


@pytest.mark.parametrize("text", ["robot.local", "127.0.0.1:0", "127.0.0.1:99999", "1.2.3.4:x"])
def test_bad_robot_address(text: str) -> None:
    with pytest.raises(ValueError, match="robot_address"):
        RobotAddress(text)
