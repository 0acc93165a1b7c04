"""Experiments 1 and 2 with each outer law on the same sim and seed, calibrated and uncalibrated.

.venv/bin/python bench/bench_alternatives.py [--experiment exp1|exp2] [--laws pi position
    admittance] [--worlds ...]

Exp2's runs, worlds and table: bench/alternatives_exp2.py (worlds "calibrated",
"uncalibrated"). Exp1's, below.

Each run is `forceplan demo exp1 --fast --config FILE --out DIR` (lockstep, seed 1) on a copy of
configs/exp1_rigid_circle.toml with `[controller] law` set: "calibrated" is the shipped file
(its [sim.truth] errors on: the plane 0.57 mm nearer, 1.4 mrad tilted, 1.5× stiffer, a 16 ms
dead time), "uncalibrated" is bench/worlds.py's `uncalibrated_exp1` (the plane 2° and 3 mm
off, 3× stiffer; "-slow": with the descent at 1 mm/s instead of 4; "-designed": with
bench_uncalibrated.py's designed descent, 20 mm/s slowing to 0.5 mm/s 8 mm above the drawn
plane), and "drawing" is the cell exactly as drawn ([sim.truth] off). `--estimation` turns
on online surface estimation with the gains by the rule (`[controller.estimation]`) in every
run ("+est" in the world's column). The figures
are read from each run's recording, so a run that faults still gives its peak force and
reason: a fault is a result, reported, not hidden.
Indexes are over the samples in `track` (only what was tracked when a run faulted).
"""

from __future__ import annotations

import argparse
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w
from alternatives_exp2 import WORLDS as EXP2_WORLDS
from alternatives_exp2 import run as run_exp2
from common import REPO, machine, run_demo
from worlds import uncalibrated_exp1

from forceplan.service.analysis.metrics import Index, exp1_indexes
from forceplan.service.analysis.telemetry import Recording, read_recording

BASE = REPO / "configs" / "exp1_rigid_circle.toml"
LAWS = ("pi", "position", "admittance")
WORLDS = ("drawing", "calibrated", "uncalibrated", "uncalibrated-slow", "uncalibrated-designed")
SLOW_APPROACH = 0.001  # m/s, "uncalibrated-slow": a quarter of exp1's 4 mm/s descent
# "-designed": bench_uncalibrated.py's descent (impact.py): 20 mm/s down to 0.5 mm/s 8 mm above
# the drawn plane (the 3 mm offset, the 1.4 mm the tilt adds at the circle's start, a margin).
DESIGNED_APPROACH = {"approach_speed": 0.02, "contact_speed": 0.0005, "slow_band": 0.008}
ESTIMATION = {"enabled": True, "adapt_gains": True}
RUN_TIMEOUT_S = 1200.0
# The daemon's watchdog raised in every copy above the sim's lockstep stall wait (2 s), so that
# a loaded machine cannot change a run (the daemon would fault on a starved sim): in lockstep
# the figures then depend only on the file and the seed.
FEEDBACK_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class Outcome:
    world: str
    law: str
    indexes: dict[str, Index]
    tracked_s: float
    peak_contact_n: float
    faults: list[str]
    wall_s: float


def with_law(
    base: Path, out: Path, law: str, *, descent: str = "", estimation: bool = False
) -> Path:
    """`base` with `[controller] law = law` (the descent "slow" or "designed", estimation on),
    its URDF path absolute and the wall-clock timeouts raised, written to `out`."""
    data = tomllib.loads(base.read_text())
    data["cell"]["urdf"] = str((base.parent / data["cell"]["urdf"]).resolve())
    data["controller"]["law"] = law
    data["safety"]["feedback_timeout"] = FEEDBACK_TIMEOUT_S
    if descent == "slow":
        data["task"]["approach"]["approach_speed"] = SLOW_APPROACH
    elif descent == "designed":
        data["task"]["approach"].update(DESIGNED_APPROACH)
    if estimation:
        data["controller"]["estimation"] = dict(ESTIMATION)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(tomli_w.dumps(data))
    return out


def world_file(world: str, folder: Path) -> Path:
    """The experiment file of a world: the drawing's (no [sim.truth] errors, no dead time), the
    shipped calibrated cell, or issue 15's uncalibrated one."""
    if world == "calibrated":
        return BASE
    if world.startswith("uncalibrated"):
        return uncalibrated_exp1(BASE, folder / "exp1_uncalibrated.toml")
    data = tomllib.loads(BASE.read_text())
    data["cell"]["urdf"] = str((BASE.parent / data["cell"]["urdf"]).resolve())
    data["sim"]["truth"] = {"enabled": False}
    out = folder / "exp1_drawing.toml"
    out.write_text(tomli_w.dumps(data))
    return out


def faults(recording: Recording, arm: str) -> list[str]:
    """The reason of every entry into `fault`, repeats counted (a fault in contact retracts
    first: its reason is carried by the retract → fault transition)."""
    reasons = [e.detail for e in recording.events if e.arm == arm and e.kind.endswith("->fault")]
    counted = {reason: reasons.count(reason) for reason in reasons}
    return [reason if n == 1 else f"{reason} (×{n})" for reason, n in counted.items()]


def peak_at_contact(recording: Recording, arm: str) -> float:
    """The largest normal force (task frame, N) before the task clock starts: the impact and
    the settle at F_d(0) (the whole run if the task never started)."""
    table = recording.cycles[arm]
    track = np.flatnonzero(table.state == "track")
    end = int(track[0]) if track.size else len(table.t)
    return float(np.nanmax(table.f[:end, 2])) if end else float("nan")


def run_one(world: str, law: str, config: Path, folder: Path) -> Outcome:
    out = folder / f"{world}-{law}"
    wall = run_demo("exp1", config, out, RUN_TIMEOUT_S)
    recording = read_recording(out / "run.mcap")
    arm = next(iter(recording.cycles))
    table = recording.cycles[arm]
    normal = recording.meta.get("surface_normal")
    track = table.state == "track"
    try:
        found = exp1_indexes(table, normal=None if normal is None else np.asarray(normal))
        indexes = {index.error: index for index in found}
    except ValueError:  # never tracked
        indexes = {}
    tracked = float(np.ptp(table.t[track])) if track.any() else 0.0
    return Outcome(
        world, law, indexes, tracked, peak_at_contact(recording, arm), faults(recording, arm), wall
    )


def _figures(index: Index | None) -> str:
    if index is None:
        return "— | — | —"
    return f"{index.rmse:.3f} | {index.mae:.3f} | {index.linf:.3f}"


def table(outcomes: list[Outcome]) -> str:
    head = (
        "| world | law | e RMSE | e MAE | e L∞ (mm) | e_fz RMSE | e_fz MAE | e_fz L∞ (N) "
        "| peak F at contact (N) | tracked (s) | faults |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = [
        f"| {o.world} | {o.law} | {_figures(o.indexes.get('e'))} | "
        f"{_figures(o.indexes.get('e_fz'))} | {o.peak_contact_n:.2f} | {o.tracked_s:.1f} | "
        f"{'; '.join(o.faults) or 'none'} |"
        for o in outcomes
    ]
    return "\n".join([head, *rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--experiment", choices=("exp1", "exp2"), default="exp1")
    parser.add_argument("--laws", nargs="+", choices=LAWS, default=list(LAWS))
    parser.add_argument("--worlds", nargs="+", choices=WORLDS + EXP2_WORLDS)
    parser.add_argument("--estimation", action="store_true", help="exp1: estimation on")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="forceplan-alternatives-"))
    print(f"machine: {machine()}")
    print(f"runs in {folder}")
    if args.experiment == "exp2":
        worlds = args.worlds or list(EXP2_WORLDS)
        unknown = sorted(set(worlds) - set(EXP2_WORLDS))
        if unknown:
            parser.error(f"exp2's worlds are {', '.join(EXP2_WORLDS)}, not {', '.join(unknown)}")
        print(run_exp2(args.laws, worlds, folder))
        return
    args.worlds = args.worlds or list(WORLDS)
    outcomes = []
    for world in args.worlds:
        base = world_file(world, folder)
        descent = world.rpartition("-")[2] if world.startswith("uncalibrated-") else ""
        name = f"{world}+est" if args.estimation else world
        for law in args.laws:
            config = folder / f"{name}-{law}.toml"
            with_law(base, config, law, descent=descent, estimation=args.estimation)
            outcome = run_one(name, law, config, folder)
            print(f"{world:>12} {law:>10}: {outcome.wall_s:.0f} s wall", flush=True)
            outcomes.append(outcome)
    print(table(outcomes))


if __name__ == "__main__":
    main()
