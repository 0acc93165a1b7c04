"""Experiment 2 with each outer law (bench_alternatives.py --experiment exp2).

Each run is `forceplan demo exp2 --fast --config FILE --out DIR` (lockstep) on a copy of
configs/exp2_cooperative_insertion.toml (the paper's gains at 25 Hz) with `[controller] law`
set and the baselines tuned for the pads as docs/baselines.md says: "calibrated" is the shipped
file (its [sim.truth]: rob2's base 1.5 mm and 1.8 mrad off, the holder and the fixed part a
millimetre off, a 16 ms dead time), "uncalibrated" bench/worlds.py's `uncalibrated_exp2` (rob2's
base 3.6 mm and 9 mrad off, the holder and the fixed part 2 mm off, the pads 3× stiffer).
The figures come from the recording (the object's records) and the sim's ground truth
(`sim_truth.json`): a run that faults still gives its peaks and its reason.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from common import REPO, run_demo
from worlds import uncalibrated_exp2

from forceplan.service.analysis.cooperative_metrics import EXP2_STAGES
from forceplan.service.analysis.metrics import Index, index
from forceplan.service.analysis.telemetry import CycleTable, Recording, read_recording
from forceplan.service.baseline_config import critically_damped

BASE = REPO / "configs" / "exp2_cooperative_insertion.toml"
WORLDS = ("calibrated", "uncalibrated")
RUN_TIMEOUT_S = 3600.0
FEEDBACK_TIMEOUT_S = 5.0  # s: as for exp1, a loaded machine cannot change a lockstep run
# The baselines' tuning for the pads (docs/baselines.md, "On the two-arm cell"): the grasp sees
# the two 20 kN/m pads in series, 10 kN/m, what the user believes.
GRASP_STIFFNESS = 1.0e4  # N/m
ADMITTANCE_SPRING = 200.0  # N/m, as on exp1
ADMITTANCE_OMEGA = 2.5  # rad/s, half the robot's position bandwidth, as on exp1


def law_tables(law: str) -> dict[str, Any]:
    """`[controller]` changes for `law`: the baselines' tables for the pads."""
    if law == "position":
        return {"law": law, "position": {"contact_stiffness": GRASP_STIFFNESS}}
    if law == "admittance":
        mass, ratio = critically_damped(GRASP_STIFFNESS, ADMITTANCE_SPRING, ADMITTANCE_OMEGA)
        table = {"mass": round(mass, 1), "damping_ratio": round(ratio, 3)}
        return {"law": law, "admittance": {**table, "stiffness": ADMITTANCE_SPRING}}
    return {"law": law}


def with_law(base: Path, out: Path, law: str) -> Path:
    """`base` with `law` and its tuning, its URDF path absolute, the wall-clock timeouts raised."""
    data = tomllib.loads(base.read_text())
    data["cell"]["urdf"] = str((base.parent / data["cell"]["urdf"]).resolve())
    data["controller"].update(law_tables(law))
    data["safety"]["feedback_timeout"] = FEEDBACK_TIMEOUT_S
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(tomli_w.dumps(data))
    return out


def world_file(world: str, folder: Path) -> Path:
    if world == "uncalibrated":
        return uncalibrated_exp2(BASE, folder / "exp2_uncalibrated.toml")
    return BASE


@dataclass(frozen=True)
class Outcome2:
    world: str
    law: str
    indexes: dict[str, Index]
    peak_grasp_n: float  # the largest grasp force in stage 1 (its F_rd ends at 35 N)
    peak_push_n: float  # the largest |F_ax| in stage 3 (F_axd ends at 20 N)
    reached_s: float  # the task clock's last value
    faults: list[str]
    truth: dict[str, Any]
    wall_s: float
    sim_problem: str = ""  # the sim's own failure (its log's last line after a traceback)


def _windowed(
    table: CycleTable, stage: str, figures: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    low, high = EXP2_STAGES[stage]
    tau = table.extra["tau"]
    return figures((tau >= low) & (tau < high))


def indexes(table: CycleTable) -> dict[str, Index]:
    """Table 1's exp2 indexes over what the run reached (a stage never reached: none)."""
    series = {
        "e": ("transport", "mm", lambda m: np.linalg.norm(table.x[m] - table.x_0[m], axis=1) * 1e3),
        "e_fz": ("grasp", "N", lambda m: table.f_d[m, 2] - table.f[m, 2]),
        "e_fx": ("insertion", "N", lambda m: table.extra["f_push_d"][m] - table.extra["f_ax"][m]),
    }
    found = {}
    for name, (stage, unit, figures) in series.items():
        values = _windowed(table, stage, figures)
        if values.size:
            found[name] = index(name, values, unit)
    return found


def _peak(values: np.ndarray) -> float:
    return float(np.max(values)) if values.size else float("nan")


def outcome(world: str, law: str, out: Path, wall: float) -> Outcome2:
    recording = read_recording(out / "run.mcap")
    table = recording.cycles["object"]
    truth_file = out / "sim_truth.json"
    truth = json.loads(truth_file.read_text()) if truth_file.exists() else {}
    tau = table.extra["tau"]
    return Outcome2(
        world,
        law,
        indexes(table),
        _peak(_windowed(table, "grasp", lambda m: table.f[m, 2])),
        _peak(_windowed(table, "insertion", lambda m: np.abs(table.extra["f_ax"][m]))),
        float(tau.max()) if tau.size else 0.0,
        faults(recording),
        truth,
        wall,
        sim_failure(out / "sim.log"),
    )


def sim_failure(log: Path) -> str:
    """The sim's last log line if it died of an exception (then its ground truth may be
    missing, and the daemon faults on the silence that follows)."""
    lines = log.read_text().splitlines() if log.exists() else []
    if not any(line.startswith("Traceback") for line in lines):
        return ""
    return next((line for line in reversed(lines) if line.strip()), "")


def faults(recording: Recording) -> list[str]:
    """The cell's fault reasons (every arm's supervisor carries the same one)."""
    arm = next(name for name in recording.cycles if name != "object")
    return sorted({e.detail for e in recording.events if e.arm == arm and e.kind.endswith("fault")})


def run_one(world: str, law: str, config: Path, folder: Path) -> Outcome2:
    out = folder / f"exp2-{world}-{law}"
    return outcome(world, law, out, run_demo("exp2", config, out, RUN_TIMEOUT_S))


def _figures(found: Index | None) -> str:
    return "— | —" if found is None else f"{found.rmse:.3f} | {found.linf:.3f}"


def _truth(truth: dict[str, Any]) -> str:
    if not truth:
        return "—"
    dropped = "dropped" if truth.get("object_dropped") else "held"
    inserted = {True: "inserted", False: "not inserted", None: "—"}[truth.get("insertion_complete")]
    return f"{dropped}, {inserted}"


def _number(value: float) -> str:
    return "—" if np.isnan(value) else f"{value:.2f}"


def _faults(o: Outcome2) -> list[str]:
    return [*o.faults, *([f"the sim died: {o.sim_problem}"] if o.sim_problem else [])]


def table(outcomes: list[Outcome2]) -> str:
    head = (
        "| world | law | e RMSE | e L∞ (mm) | e_fz RMSE | e_fz L∞ (N) | e_fx RMSE | e_fx L∞ (N) "
        "| peak grasp (N) | peak push (N) | task clock (s) | part | faults |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = [
        f"| {o.world} | {o.law} | {_figures(o.indexes.get('e'))} | "
        f"{_figures(o.indexes.get('e_fz'))} | {_figures(o.indexes.get('e_fx'))} | "
        f"{_number(o.peak_grasp_n)} | {_number(o.peak_push_n)} | {o.reached_s:.1f} | "
        f"{_truth(o.truth)} | {'; '.join(_faults(o)) or 'none'} |"
        for o in outcomes
    ]
    return "\n".join([head, *rows])


def run(laws: list[str], worlds: list[str], folder: Path) -> str:
    outcomes = []
    for world in worlds:
        base = world_file(world, folder)
        for law in laws:
            config = with_law(base, folder / f"exp2-{world}-{law}.toml", law)
            found = run_one(world, law, config, folder)
            print(f"exp2 {world:>12} {law:>10}: {found.wall_s:.0f} s wall", flush=True)
            outcomes.append(found)
    return table(outcomes)
