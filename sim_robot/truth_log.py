"""Ground truth, kept apart from what the service sees: what only the sim knows, every cycle.

`python -m forceplan.sim_robot CONFIG --truth DIR` writes, when it stops:

- `DIR/sim_truth.npz` (compressed numpy arrays, one row per EGM cycle): `t`; per arm the true
  contact force on the tool (cell frame) and motors on; with an object its pose (`object_p`,
  `object_quat` [w, x, y, z]), velocities, per pad the contact force and moment on the pad
  (cell frame, about the pad's centre), normal force, contact, slip (m) and twist (rad) since
  the contact began; the holder's and the floor's normal force; the insertion depth, the fixed
  part's phase (fixture.py) and axial force; lifted and dropped;
- `DIR/sim_truth.json`: the summary (`object_dropped`, `insertion_complete` (null without a
  fixture), `max_slip_m` (the largest sliding of the object over either pad while both held it),
  the breakaway, the jam) and the world that was simulated (the errors applied, true poses).

The service never reads these; tests and benchmarks compare with them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from forceplan.sim_robot.cell import Cell


class TruthRecorder:
    def __init__(self, cell: Cell) -> None:
        self.cols: dict[str, list[Any]] = {}
        self.names = [a.name for a in cell.arms]

    def _put(self, name: str, value: Any) -> None:
        self.cols.setdefault(name, []).append(value)

    def record(self, cell: Cell) -> None:
        put = self._put
        put("t", cell.t)
        put(
            "arm_force",
            [tuple((a.base_true.rotation @ a.contact_force).tolist()) for a in cell.arms],
        )
        put("arm_motors_on", [a.motors_on for a in cell.arms])
        world = cell.world
        if world is None:
            return
        body, pw = world.body, world.last
        n = world.pads.n
        put("object_p", body.p)
        put("object_quat", tuple(body.quaternion.tolist()))
        put("object_v", body.v)
        put("object_w", body.w)
        zero = [(0.0, 0.0, 0.0)] * n
        put("pad_force", zero if pw is None else pw.force)
        put("pad_moment", zero if pw is None else pw.moment)
        put("pad_normal_force", [0.0] * n if pw is None else pw.normal_force)
        put("pad_contact", [False] * n if pw is None else pw.active)
        put("pad_slip", [world.pads.slip(i) for i in range(n)])
        put("pad_twist", list(world.pads.twist))
        put("holder_force", 0.0 if world.holder is None else world.holder.normal_force)
        put("floor_force", world.floor.normal_force)
        fx = world.fixture
        put("insertion_depth", math.nan if fx is None else max(fx.depth, -1.0))
        put("fixture_phase", -1 if fx is None else fx.phase)
        put("fixture_force", 0.0 if fx is None else fx.axial_force)
        put("lifted", world.lifted)
        put("dropped", world.dropped)

    def arrays(self) -> dict[str, Any]:
        """Column name → numpy array (Any: numpy's stubs type savez's keywords as its flags)."""
        return {k: np.asarray(v) for k, v in self.cols.items()}

    def save(self, folder: Path, cell: Cell) -> dict[str, Any]:
        folder.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(folder / "sim_truth.npz", **self.arrays())
        out = summary(cell)
        (folder / "sim_truth.json").write_text(json.dumps(out, indent=2) + "\n")
        return out


def summary(cell: Cell) -> dict[str, Any]:
    world = cell.world
    truth = cell.truth
    out: dict[str, Any] = {
        "t_end_s": cell.t,
        "cycles": cell.cycle,
        "object": None,
        "object_dropped": False,
        "insertion_complete": None,
        "max_slip_m": 0.0,
        "arms": {
            a.name: {
                "max_contact_force_n": a.max_contact_force,
                "motors_on": a.motors_on,
                "stop_reason": a.stop_reason,
                "true_base_xyz": a.base_true.translation.tolist(),
                "true_base_rpy": _rpy(a.base_true.rotation),
            }
            for a in cell.arms
        },
        "truth": truth.model_dump(),
    }
    if world is None:
        return out
    obj = world.obj
    out.update(
        object=obj.kind,
        object_dropped=world.dropped,
        dropped_at_s=world.dropped_at,
        insertion_complete=world.insertion_complete,
        max_slip_m=world.max_slip,
        max_twist_rad=world.max_twist,
        true_object={
            "mass": obj.mass,
            "size": None if obj.half is None else (2.0 * obj.half).tolist(),
            "diameter": None if obj.radius is None else 2.0 * obj.radius,
            "initial_xyz": obj.pose.translation.tolist(),
            "initial_rpy": _rpy(obj.pose.rotation),
        },
        final_object_xyz=list(world.body.p),
    )
    fx = world.fixture
    if fx is not None:
        out.update(
            jammed=fx.jammed,
            breakaway_t_s=fx.breakaway_t,
            breakaway_force_n=fx.breakaway_force if fx.breakaway_t is not None else None,
            max_insertion_depth_m=fx.max_depth,
            misalignment_at_last_contact={
                "lateral_m": fx.misalignment[0],
                "tilt_rad": fx.misalignment[1],
                "roll_rad": fx.misalignment[2],
            },
        )
    return out


def _rpy(rot: np.ndarray) -> list[float]:
    import pinocchio as pin

    out: list[float] = pin.rpy.matrixToRpy(rot).tolist()
    return out
