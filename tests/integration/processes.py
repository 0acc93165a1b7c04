"""The daemon and the sim as real processes on loopback, as the demo starts them."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

from forceplan.service.processes import REPO_ROOT, CellProcesses, running_cell

REPO = REPO_ROOT
CONFIGS = REPO_ROOT / "configs"

__all__ = ["CONFIGS", "REPO", "progress", "running_cell"]


def progress(cell: CellProcesses, timeout: float = 120.0) -> Iterator[dict[str, Any]]:
    """The daemon's progress per arm, until it exits or `timeout` s pass."""
    assert cell.daemon.stdout is not None
    deadline = time.monotonic() + timeout
    for line in cell.daemon.stdout:
        if time.monotonic() > deadline:
            return
        try:
            message = json.loads(line)
        except json.JSONDecodeError:
            continue
        yield message["progress"]
