"""Experiment 1 accuracy at several outer-loop rates (sim in lockstep, sensor noise on).

.venv/bin/python bench/bench_exp1.py [--rates 25 250] [--transport egm]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import REPO, machine

from service.metrics import PAPER_TABLE1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rates", type=float, nargs="+", default=[25.0, 250.0])
    parser.add_argument("--transport", default="egm")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    paper = {index.error: index for index in PAPER_TABLE1["exp1"]}
    print(
        "paper : "
        + "  ".join(f"{e} RMSE {i.rmse:.4f} L∞ {i.linf:.4f} {i.unit}" for e, i in paper.items())
    )
    for rate in args.rates:
        out = Path(tempfile.mkdtemp(prefix=f"forceplan-exp1-{rate:g}hz-"))
        command = [sys.executable, "-m", "service.cli", "demo", "exp1", "--fast"]
        command += ["--rate", str(rate), "--out", str(out), "--transport", args.transport]
        started = time.perf_counter()
        subprocess.run(command, cwd=REPO, check=True, capture_output=True)
        wall = time.perf_counter() - started
        metrics = json.loads((out / "metrics.json").read_text())
        figures = "  ".join(
            f"{i['error']} RMSE {i['rmse']:.4f} MAE {i['mae']:.4f} L∞ {i['linf']:.4f} {i['unit']}"
            for i in metrics["indexes"]
        )
        print(f"{rate:>5g} Hz ({args.transport}): {figures}  [{wall:.0f} s wall, {out}]")


if __name__ == "__main__":
    main()
