"""Run every benchmark in bench/ one after the other (each prints its own figures).

`bench_zenoh_service.py` is not a benchmark: it is the stand-in daemon the zenoh benchmarks
and tests start.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
NOT_BENCHMARKS = {"bench_zenoh_service.py"}

if __name__ == "__main__":
    failures = 0
    for script in sorted(HERE.glob("bench_*.py")):
        if script.name in NOT_BENCHMARKS:
            continue
        print(f"\n=== {script.name}", flush=True)
        failures += subprocess.run([sys.executable, str(script)], cwd=HERE).returncode != 0
    sys.exit(1 if failures else 0)
