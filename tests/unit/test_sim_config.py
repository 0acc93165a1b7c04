"""The sim's config models: exp1 loads, broken configs are refused naming the field."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest

from forceplan.adapters.cellfile import ConfigError
from forceplan.sim_robot.config import load_config, parse_config
from forceplan.sim_robot.scenarios import EXP1, load_raw


def _parse(mutate: Any) -> None:
    raw = copy.deepcopy(load_raw())
    mutate(raw)
    parse_config(raw, EXP1.parent)


def test_exp1_loads() -> None:
    cfg, urdf = load_config(EXP1)
    assert urdf.name == "irb2400.urdf"
    assert cfg.sim.steps_per_cycle * 1000 == cfg.sim.physics_hz * cfg.sim.cycle_ms
    assert [a.name for a in cfg.sim.arms] == [a.name for a in cfg.cell.arms]


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda r: r["sim"]["motion"].update(gain_k=30.0), "sim.motion.gain_k"),
        (lambda r: r["sim"].update(cycle_ms=6), "sim.cycle_ms"),
        (lambda r: r["sim"]["contact"].update(kind="jelly"), "sim.contact.kind"),
        (lambda r: r["sim"]["ft"].update(colour="red"), "sim.ft.colour"),
        (lambda r: r["cell"]["tool"].update(tip_radius=-1.0), "cell.tool.tip_radius"),
        (lambda r: r["cell"]["surface"].update(normal=[0.0, 0.0, 2.0]), "cell.surface.normal"),
        (lambda r: r["sim"]["arms"][0].update(initial_joints=[0.0] * 5), "initial_joints"),
        (lambda r: r["sim"]["arms"][0].update(name="rob9"), "sim.arms"),
        (lambda r: r["sim"].update(physics_hz=1100), "physics_hz"),
    ],
)
def test_broken_config_names_the_field(mutate: Any, field: str) -> None:
    with pytest.raises(ConfigError) as exc:
        _parse(mutate)
    assert field in str(exc.value)


def test_other_tables_are_ignored() -> None:
    _parse(lambda r: r.update(controller={"anything": 1}, task={"x": [1, 2]}))


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\n")
    with pytest.raises(ConfigError):
        load_config(bad)
