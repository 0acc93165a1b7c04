"""`[sim.netft.<arm>]` and `[sim.tool_truth]`: validation, and the true tool in the sensor."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from forceplan.adapters.cellfile import ConfigError
from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.scenarios import config


def box(**kw: Any) -> dict[str, Any]:
    return {"sim": {"netft": {"rob1": {"host": "127.0.0.1", "port": 0, **kw}}}}


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        (box(rate_hz=0), "rate_hz"),
        (box(loss=1.0), "loss"),
        (box(counts_per_force=0.0), "counts_per_force"),
        (box(typo=1), "typo"),
        (box(faults=[{"kind": "melt", "at_s": 1.0}]), "kind"),
        ({"sim": {"tool_truth": {}}}, "tool_truth"),
        ({"sim": {"tool_truth": {"mass": -1.0}}}, "mass"),
    ],
)
def test_bad_netft_config_names_the_field(overrides: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        config(overrides)


def test_tool_truth_changes_the_weight_the_sensor_reads() -> None:
    cfg, urdf = config({"sim": {"tool_truth": {"mass": 1.3}, "ft": {"noise_force_std": 0.0}}})
    heavy = Cell(cfg, str(urdf))
    cfg0, _ = config({"sim": {"ft": {"noise_force_std": 0.0}}})
    nominal = Cell(cfg0, str(urdf))
    bias = np.array(cfg.sim.ft.bias[:3])
    f_heavy = np.linalg.norm(heavy.feedback(0).measured_force[:3] - bias)
    f_nominal = np.linalg.norm(nominal.feedback(0).measured_force[:3] - bias)
    assert f_heavy == pytest.approx(1.3 * 9.81, rel=1e-6)
    assert f_nominal == pytest.approx(1.0 * 9.81, rel=1e-6)
    assert heavy.arms[0].tool.mass == 1.3 and nominal.arms[0].tool.mass == 1.0
