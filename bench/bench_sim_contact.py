"""The sim's own cost per 4 ms cycle, in process: free space, and the tip in contact.

    .venv/bin/python bench/bench_sim_contact.py [--cycles 2000]

exp1's realistic world (`[sim.truth]`), seed 1. In contact the tip is held 0.1 mm into the
plane. Printed p50 per cycle: the physics (`Cell.step_cycle`: four 1 kHz steps), the feedback
(`Cell.feedback`) and its EGM encoding. A lockstep client that leaves the arm in free space
(the echo) costs the sim the first row; one that drives it into contact, the second.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import machine

from forceplan.adapters.egm.session import RobotSession
from forceplan.sim_robot.motion import SimpleCommand
from forceplan.sim_robot.scenarios import make_cell, surface_target
from forceplan.sim_robot.transport import feedback_fields

WARM_UP_CYCLES = 300


def cycle_costs(depth: float | None, cycles: int) -> tuple[float, list[float]]:
    """The contact force at the end (N) and the p50 of each part (µs)."""
    cell = make_cell(seed=1, ideal=False)
    arm = cell.arms[0]
    q = arm.plant.q.copy() if depth is None else surface_target(arm, cell, depth)
    session = RobotSession(sensor_addr=("127.0.0.1", 9))
    for _ in range(WARM_UP_CYCLES):
        cell.accept(0, SimpleCommand(joints=q))
        cell.step_cycle()
    parts = np.empty((cycles, 3))
    for k in range(cycles):
        cell.accept(0, SimpleCommand(joints=q))
        t0 = time.perf_counter()
        cell.step_cycle()
        t1 = time.perf_counter()
        feedback = cell.feedback(0)
        t2 = time.perf_counter()
        session.build_feedback(cell.t, **feedback_fields(feedback, 10.0))
        parts[k] = (t1 - t0, t2 - t1, time.perf_counter() - t2)
    force = float(np.linalg.norm(arm.contact_force))
    return force, (np.median(parts, axis=0) * 1e6).tolist()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=2000)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    for name, depth in (("free space", None), ("in contact", 1e-4)):
        force, (physics, feedback, encode) = cycle_costs(depth, args.cycles)
        print(
            f"{name:10s}  force {force:6.1f} N  physics p50 {physics:6.1f} us"
            f"  feedback {feedback:5.1f} us  encode {encode:5.1f} us"
        )


if __name__ == "__main__":
    main()
