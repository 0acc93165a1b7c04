"""A daemon killed mid-task (SIGKILL, real processes): `forceplan report` still gives the table
of what was recorded, with a note of what was recovered and the caveats above the comparison."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from .processes import CONFIGS, REPO, progress, running_cell

pytestmark = pytest.mark.integration


@pytest.mark.timeout(420)
def test_report_of_a_daemon_killed_mid_task(tmp_path: Path) -> None:
    config = CONFIGS / "exp1_rigid_circle.toml"
    last_seen = 0.0
    with running_cell(config, tmp_path, exit_when_done=False) as cell:
        for arms in progress(cell, timeout=240.0):  # generous: 2 shared cores
            arm = arms["rob1"]
            last_seen = float(arm["t"])
            if arm["state"] == "track" and arm["task_t"] > 8.0:
                break
        else:
            pytest.fail("the task never reached track")
        # The recording's writer is a child process that completes the file when only the
        # daemon dies; kill it as well (a machine reset, a cgroup kill) to leave a cut file.
        writers = _children(cell.daemon.pid)
        assert writers, "no recording writer process under the daemon"
        for pid in writers:
            os.kill(pid, signal.SIGKILL)
        cell.daemon.send_signal(signal.SIGKILL)
        assert cell.daemon.wait(timeout=30) == -signal.SIGKILL
    recording = tmp_path / "run.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "forceplan.service.cli", "report", str(recording)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "note:" in out and "recovered" in out and "no summary" in out, out
    assert "caveat:" in out and "did not run to its end" in out
    assert out.index("caveat:") < out.index("vs paper Table 1") < out.index("0.9040")
    metrics = json.loads((tmp_path / "report-1" / "metrics.json").read_text())
    cover = metrics["coverage"]
    assert cover["complete"] is False and cover["recording_complete"] is False
    assert 6.0 < cover["tracked_s"] < 60.0
    # What the kill lost: the last recovered cycle is within a second (robot time) of the last
    # progress line the daemon printed before it died.
    window = cover["window"]
    print(f"last progress t={last_seen:.2f} s, last recovered track cycle t={window[1]:.2f} s")
    assert window[1] > last_seen - 1.0
    assert not (tmp_path / "metrics.json").exists()  # the run's folder was not written over


def _children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(p) for p in text.split()]
