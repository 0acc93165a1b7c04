"""Small helpers shared by the tests and the benchmarks: build a cell from an experiment file with
overrides, and compute targets relative to the surface. Virtual time only; no sockets."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.sim_robot.arm import Arm
from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.config import SimFile, parse_config

F64 = NDArray[np.float64]
ROOT = Path(__file__).resolve().parent.parent
EXP1 = ROOT / "configs" / "exp1_rigid_circle.toml"
EXP2 = ROOT / "configs" / "exp2_cooperative_insertion.toml"
EXP3 = ROOT / "configs" / "exp3_basketball.toml"


def _merge(base: dict[str, Any], over: dict[str, Any]) -> None:
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = v


def load_raw(path: Path = EXP1) -> dict[str, Any]:
    return tomllib.loads(path.read_text())


def config(overrides: dict[str, Any] | None = None, path: Path = EXP1) -> tuple[SimFile, Path]:
    raw = copy.deepcopy(load_raw(path))
    if overrides:
        _merge(raw, overrides)
    return parse_config(raw, path.parent)


def make_cell(
    overrides: dict[str, Any] | None = None,
    seed: int | None = None,
    *,
    ideal: bool = True,
    path: Path = EXP1,
) -> Cell:
    """A cell from an experiment file; by default the ideal world (the drawing: no errors, no
    dead time), which the hand calculations in the tests assume. `ideal=False`: `[sim.truth]`."""
    cfg, urdf = config(overrides, path)
    return Cell(cfg, str(urdf), seed=seed, ideal=ideal)


def surface_target(arm: Arm, cell: Cell, depth: float) -> F64:
    """Joints that put the tip `depth` metres into the surface below the current TCP (world
    normal direction), keeping the orientation; solved with the robot's own IK."""
    surf = cell.cfg.cell.surface
    assert surf is not None
    n_w = np.array(surf.normal)
    tcp_w = arm.tcp_world()
    p_w = tcp_w.translation
    tool_z = tcp_w.rotation[:, 2]
    r = cell.cfg.cell.tool.tip_radius
    gap = float(n_w @ (p_w - r * tool_z - np.array(surf.point))) - r
    goal = pin.SE3(tcp_w.rotation, p_w - (gap + depth) * n_w)
    q, ok = arm.ik.solve(arm.base_true.inverse() * goal, arm.plant.q)
    assert ok
    return q


def servo_sinusoid_error(arm: Arm, seconds: float) -> F64:
    """Drive the sealed PID's set-point directly with joint sinusoids (0.5 Hz, up to 1.6 rad/s,
    eased in over 0.5 s) and return the largest |q − q_sp| per joint after the first second.
    Leaves the arm at the last set-point."""
    from forceplan.sim_robot.motion import Mci

    arm.motion.mci = Mci.STOPPED
    arm.use_kernel = False
    q0 = arm.plant.q.copy()
    amp = np.array([0.2, 0.15, 0.15, 0.3, 0.3, 0.5])
    w = 2 * math.pi * 0.5
    emax = np.zeros(6)
    for k in range(round(seconds / arm.dt)):
        t = k * arm.dt
        s = min(1.0, t / 0.5) ** 2
        arm.motion.q_sp[:] = q0 + amp * math.sin(w * t) * s
        arm.motion.v_sp[:] = amp * w * math.cos(w * t) * s
        arm.step()
        if t > 1.0:
            emax = np.maximum(emax, np.abs(arm.plant.q - arm.motion.q_sp))
    return emax


def run(cell: Cell, seconds: float) -> None:
    for _ in range(round(seconds / cell.cycle_s)):
        cell.step_cycle()


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(raw: dict[str, Any], prefix: str = "") -> str:
    """A minimal TOML writer for experiment files (tables, arrays of tables, scalars, lists)."""
    lines: list[str] = []
    tables: list[tuple[str, Any]] = []
    for k, v in raw.items():
        if isinstance(v, dict) or (isinstance(v, list) and v and isinstance(v[0], dict)):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables:
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            lines.append(f"\n[{name}]")
            lines.append(dump_toml(v, name + "."))
        else:
            for item in v:
                lines.append(f"\n[[{name}]]")
                lines.append(dump_toml(item, name + "."))
    return "\n".join(x for x in lines if x)


def write_config(path: Path, overrides: dict[str, Any] | None = None, source: Path = EXP1) -> Path:
    """An experiment file (exp1 unless `source`) with overrides, written to `path` with an
    absolute URDF path; for subprocess tests."""
    raw = copy.deepcopy(load_raw(source))
    if overrides:
        _merge(raw, overrides)
    raw["cell"]["urdf"] = str((source.parent / raw["cell"]["urdf"]).resolve())
    path.write_text(dump_toml(raw) + "\n")
    return path


def grasp_targets(rotation: F64, centre: F64, gap: float) -> list[tuple[F64, F64]]:
    """Pose targets (cell frame: position, quaternion [w, x, y, z]) for two pads on either side
    of an object whose z axis is the grasp axis (the exp2/exp3 convention): arm 1's pad at
    centre − gap·z facing +z, arm 2's at centre + gap·z facing −z, tool x along −y."""
    z, y = rotation[:, 2], rotation[:, 1]
    out = []
    for side in (1.0, -1.0):
        z_tool = side * z
        x_tool = -y
        y_tool = np.array(
            [
                z_tool[1] * x_tool[2] - z_tool[2] * x_tool[1],
                z_tool[2] * x_tool[0] - z_tool[0] * x_tool[2],
                z_tool[0] * x_tool[1] - z_tool[1] * x_tool[0],
            ]
        )
        quat = pin.Quaternion(np.column_stack([x_tool, y_tool, z_tool]))
        quat.normalize()
        out.append((centre - side * gap * z, np.array([quat.w, quat.x, quat.y, quat.z])))
    return out
