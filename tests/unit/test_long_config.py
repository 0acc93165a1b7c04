"""configs/exp1_rigid_circle_long.toml is exp1 ten times over, and nothing else."""

from __future__ import annotations

import tomllib

from forceplan.service.config import load_experiment
from forceplan.sim_robot.config import load_config
from tests.integration.processes import CONFIGS

LONG = CONFIGS / "exp1_rigid_circle_long.toml"
SHORT = CONFIGS / "exp1_rigid_circle.toml"


def test_the_long_variant_differs_only_in_the_task_duration_and_name() -> None:
    long, short = tomllib.loads(LONG.read_text()), tomllib.loads(SHORT.read_text())
    assert long["task"].pop("duration") == 600.0 and short["task"].pop("duration") == 60.0
    long["task"].pop("name")
    short["task"].pop("name")
    assert long == short
    circle = long["task"]["trajectory"][0]
    assert circle["kind"] == "circle" and 600.0 / circle["period"] == 10.0


def test_both_processes_accept_it() -> None:
    config = load_experiment(LONG)
    assert config.task.duration == 600.0 and config.experiment == "exp1"
    load_config(LONG)
