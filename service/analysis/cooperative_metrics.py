"""Experiments 2 and 3 (two arms, one object): the paper's Table 1 indexes from a recording.

The cooperative daemon records the object as a pseudo-arm `object`: its centre measured from
both arms' forward kinematics (`x`, as the paper measures it) and desired (`x_0`), the grasp
(relative) force in the object frame (`f`, `f_d`), and per cycle `extra` scalars: the task
clock `tau`, the object's turn since the grasp about its axes (`theta_x|y|z`, desired
`..._d`), the absolute force along its axes (`f_ax|y|z`) and the desired push `f_push_d`.
Windows are on the task clock, with the paper's stage times:

- exp2: `e` = ‖x − x_0‖ (mm) over stage 2 (20–140 s); `e_fz` = F_rzd − F_rz (N) over stage 1
  (0–20 s, the grasp of its Fig. 10); `e_fx` = F_axd − F_ax (N) over stage 3 (140 s to the end).
- exp3: `e_ya` = y_ad − y_a (mm) over stage 3 (108–186 s); `e_theta` = ϑ_d − ϑ about the
  object's grasp axis (deg) over stage 2 (42–102 s); `e_fz` (N) over stages 1–3 (0–186 s).
"""

from __future__ import annotations

import numpy as np

from forceplan.service.analysis.metrics import Index, index
from forceplan.service.analysis.telemetry import CycleTable

EXP2_STAGES = {"grasp": (0.0, 20.0), "transport": (20.0, 140.0), "insertion": (140.0, 1e9)}
EXP3_STAGES = {"rotation": (42.0, 102.0), "motion": (108.0, 186.0), "grasp": (0.0, 186.0)}


def _window(table: CycleTable, window: tuple[float, float]) -> np.ndarray:
    tau = table.extra.get("tau")
    if tau is None:
        raise ValueError("the object's records carry no task clock (extra 'tau')")
    mask = (tau >= window[0]) & (tau < window[1])
    if not np.any(mask):
        raise ValueError(f"no object samples with the task clock in {window} s")
    return mask


def exp2_indexes(table: CycleTable) -> list[Index]:
    transport = _window(table, EXP2_STAGES["transport"])
    grasp = _window(table, EXP2_STAGES["grasp"])
    insertion = _window(table, EXP2_STAGES["insertion"])
    e = np.linalg.norm(table.x[transport] - table.x_0[transport], axis=1) * 1e3
    e_fz = table.f_d[grasp, 2] - table.f[grasp, 2]
    e_fx = table.extra["f_push_d"][insertion] - table.extra["f_ax"][insertion]
    return [
        index("e", e, "mm", reference=table.x_0[transport] * 1e3),
        index("e_fz", e_fz, "N", reference=table.f_d[grasp, 2]),
        index("e_fx", e_fx, "N", reference=table.extra["f_push_d"][insertion]),
    ]


def exp3_indexes(table: CycleTable, grasp_axis: str = "z") -> list[Index]:
    rotation = _window(table, EXP3_STAGES["rotation"])
    motion = _window(table, EXP3_STAGES["motion"])
    grasp = _window(table, EXP3_STAGES["grasp"])
    e_ya = (table.x_0[motion, 1] - table.x[motion, 1]) * 1e3
    theta = table.extra[f"theta_{grasp_axis}"][rotation]
    theta_d = table.extra[f"theta_{grasp_axis}_d"][rotation]
    e_fz = table.f_d[grasp, 2] - table.f[grasp, 2]
    return [
        index("e_ya", e_ya, "mm", reference=table.x_0[motion, 1] * 1e3),
        index("e_theta", np.degrees(theta_d - theta), "deg", reference=np.degrees(theta_d)),
        index("e_fz", e_fz, "N", reference=table.f_d[grasp, 2]),
    ]


COOPERATIVE_INDEXES = {"exp2": exp2_indexes, "exp3": exp3_indexes}
