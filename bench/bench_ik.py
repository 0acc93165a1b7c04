"""Timing of forceplan.service.core.kinematics: IK from nearby seeds, FK and the TCP Jacobian.

Run: .venv/bin/python bench/bench_ik.py [--solves 2000] [--seed-spread 0.05]

The IK runs inside the 250 Hz outer loop (4 ms per cycle), so what matters is the time of one
solve from a nearby seed (the previous cycle's solution) and its tail.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from forceplan.service.core.kinematics import ArmKinematics  # noqa: E402

URDF = ROOT / "configs" / "robots" / "irb2400.urdf"


def _percentiles_us(samples: list[float]) -> str:
    a = np.asarray(samples) * 1e6
    p50, p99, worst = np.percentile(a, [50, 99, 100])
    return f"p50 {p50:7.1f} us   p99 {p99:7.1f} us   max {worst:7.1f} us"


def _regular_q(rng: np.random.Generator, arm: ArmKinematics) -> np.ndarray:
    """A random configuration away from the wrist and shoulder singularities."""
    while True:
        q = rng.uniform(arm.lower, arm.upper)
        wrist = arm.tool0_pose(q).act(np.array([0.0, 0.0, -0.085]))
        if abs(q[4]) > 0.1 and float(np.hypot(wrist[0], wrist[1])) > 0.15:
            return q


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=2000)
    parser.add_argument("--seed-spread", type=float, default=0.05, help="rad, seed = q + U(±s)")
    args = parser.parse_args()

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
        f"python {platform.python_version()}, numpy {np.__version__}, pinocchio {pin.__version__}"
    )
    tcp = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.2]))  # a 0.2 m probe
    arm = ArmKinematics(URDF, tcp=tcp)
    rng = np.random.default_rng(0)

    configs = [_regular_q(rng, arm) for _ in range(args.solves)]
    targets = [arm.tcp_pose(q) for q in configs]
    seeds = [
        np.clip(q + rng.uniform(-args.seed_spread, args.seed_spread, 6), arm.lower, arm.upper)
        for q in configs
    ]

    fk_times, jac_times = [], []
    for q in configs:
        t0 = time.perf_counter()
        arm.tcp_pose(q)
        t1 = time.perf_counter()
        arm.jacobian(q)
        t2 = time.perf_counter()
        fk_times.append(t1 - t0)
        jac_times.append(t2 - t1)

    ik_times: list[float] = []
    iterations: list[int] = []
    reasons: Counter[str] = Counter()
    for target, seed in zip(targets, seeds, strict=True):
        t0 = time.perf_counter()
        r = arm.ik(target, seed)
        ik_times.append(time.perf_counter() - t0)
        iterations.append(r.iterations)
        reasons[r.reason] += 1

    # failures cost the most: a target the arm cannot converge to (stretched elbow, outside
    # joint 3's range) runs until the stall/iteration limit
    stretched = np.array([0.3, 0.2, -np.arctan2(0.755, 0.135), 0.5, 0.6, -0.4])
    hard_target = arm.tcp_pose(stretched)
    hard_seed = np.clip(stretched + 0.05, arm.lower, arm.upper)
    fail_times: list[float] = []
    fail_reasons: Counter[str] = Counter()
    for _ in range(200):
        t0 = time.perf_counter()
        r = arm.ik(hard_target, hard_seed)
        fail_times.append(time.perf_counter() - t0)
        fail_reasons[r.reason] += 1

    print(f"FK (tcp_pose)      {_percentiles_us(fk_times)}")
    print(f"Jacobian           {_percentiles_us(jac_times)}")
    print(f"IK {args.solves} solves from seeds within ±{args.seed_spread} rad:")
    print(f"  time             {_percentiles_us(ik_times)}")
    it = np.asarray(iterations)
    print(f"  iterations       median {np.median(it):.0f}, max {it.max()}")
    print(f"  outcomes         {dict(reasons)}")
    print("IK failing solve (stretched-elbow target, 200 solves):")
    print(f"  time             {_percentiles_us(fail_times)}")
    print(f"  outcomes         {dict(fail_reasons)}")


if __name__ == "__main__":
    main()
