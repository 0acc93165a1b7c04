"""The sim's config models: exp1 loads, broken configs are refused naming the field."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest

from forceplan.adapters.cellfile import ConfigError
from forceplan.sim_robot.config import load_config, parse_config
from forceplan.sim_robot.scenarios import EXP1, EXP2, EXP3, load_raw
from forceplan.sim_robot.world_config import effective_truth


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


@pytest.mark.parametrize("path", [EXP2, EXP3])
def test_the_two_arm_files_load(path: Path) -> None:
    cfg, _ = load_config(path)
    assert [a.egm_port for a in cfg.cell.arms] == [6511, 6512]
    assert all(a.j23_coupled for a in cfg.cell.arms)
    assert cfg.cell.object is not None and cfg.cell.holder is not None
    assert cfg.sim.truth is not None and cfg.sim.truth.enabled
    assert cfg.sim.truth.egm_dead_time_s == pytest.approx(0.016)
    assert (cfg.cell.fixture is not None) == (path == EXP2)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda r: r["cell"]["object"].pop("size"), "cell.object"),
        (lambda r: r["cell"]["object"].update(diameter=0.2), "cell.object"),
        (lambda r: r["cell"]["object"].update(mass=float("nan")), "cell.object.mass"),
        (lambda r: r["cell"]["fixture"].update(stroke=-0.01), "cell.fixture.stroke"),
        (lambda r: r["cell"]["holder"].update(height=1.0), "cell.holder.height"),
        (lambda r: r["cell"].pop("object"), "needs an object"),
        (lambda r: r["sim"]["object"]["pad"].update(stiffness=0.0), "sim.object.pad.stiffness"),
        (lambda r: r["sim"]["object"]["fixture"].update(jam=1), "sim.object.fixture.jam"),
        (lambda r: r["sim"]["truth"]["holder_error"].update(rpy=[0.0, 0.0, 2.0]), "holder_error"),
        (lambda r: r["sim"]["truth"].update(egm_dead_time_s=0.5), "egm_dead_time_s"),
        (lambda r: r["sim"]["truth"]["base_error"]["rob2"].update(xyz=[0.1, 0, 0]), "rob2"),
    ],
)
def test_a_broken_two_arm_file_names_the_field(mutate: Any, field: str) -> None:
    raw = copy.deepcopy(load_raw(EXP2))
    mutate(raw)
    with pytest.raises(ConfigError) as exc:
        parse_config(raw, EXP2.parent)
    assert field in str(exc.value)
    assert "\n" not in str(exc.value)


def test_the_ideal_world_flag_and_key_turn_the_errors_off() -> None:
    cfg, _ = load_config(EXP2)
    assert effective_truth(cfg.sim.truth, ideal=True).egm_dead_time_s == 0.0
    off = effective_truth(
        cfg.sim.truth.model_copy(update={"enabled": False}) if cfg.sim.truth else None
    )
    assert off.base_error == {} and off.egm_dead_time_s == 0.0
    assert effective_truth(None).egm_dead_time_s == pytest.approx(0.016)  # absent: defaults
