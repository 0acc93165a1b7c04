"""Whether two lockstep runs agree: metrics.json to 12 significant digits and the sim's ground
truth (sim_truth.npz) bit for bit. For a change meant to leave the results alone.

    .venv/bin/forceplan demo exp1 --fast --seed 1 --out /tmp/before   # on the old tree
    .venv/bin/forceplan demo exp1 --fast --seed 1 --out /tmp/after    # on the new one
    .venv/bin/python bench/compare_runs.py /tmp/before /tmp/after

`latency_*` entries (wall-clock figures) are skipped. Exit status 1 when anything differs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

TIMING_KEYS = ("latency",)  # wall-clock figures: never equal between two runs


def json_differences(a: object, b: object, where: str = "") -> list[str]:
    """Where two parsed JSON documents differ (floats compared to 12 significant digits)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for key in sorted(set(a) | set(b)):
            if any(skip in key for skip in TIMING_KEYS):
                continue
            if key not in a or key not in b:
                out.append(f"{where}/{key}: on one side only")
            else:
                out += json_differences(a[key], b[key], f"{where}/{key}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items vs {len(b)}"]
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in json_differences(x, y, f"{where}[{i}]")
        ]
    if isinstance(a, float) and isinstance(b, float):
        if f"{a:.11e}" == f"{b:.11e}":
            return []
        return [f"{where}: {a!r} vs {b!r} (relative {abs(a - b) / max(abs(a), abs(b)):.1e})"]
    return [] if a == b else [f"{where}: {a!r} vs {b!r}"]


def truth_differences(a: Path, b: Path) -> list[str]:
    """The arrays of two sim_truth.npz files that are not bit-identical."""
    with np.load(a) as ta, np.load(b) as tb:
        if set(ta.files) != set(tb.files):
            return [f"sim_truth arrays {sorted(ta.files)} vs {sorted(tb.files)}"]
        return [
            f"sim_truth {name}: differs"
            for name in ta.files
            if ta[name].shape != tb[name].shape or ta[name].tobytes() != tb[name].tobytes()
        ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    metrics = [json.loads((run / "metrics.json").read_text()) for run in (args.before, args.after)]
    found = json_differences(*metrics)
    print(f"metrics.json: {len(found)} differences at 12 significant digits (latency_* skipped)")
    truth = truth_differences(args.before / "sim_truth.npz", args.after / "sim_truth.npz")
    print("sim_truth.npz: " + ("bit-identical" if not truth else f"{len(truth)} arrays differ"))
    for line in found + truth:
        print(f"  {line}")
    raise SystemExit(1 if found or truth else 0)


if __name__ == "__main__":
    main()
