"""Load identification as the operator runs it: `forceplan client identify-load` to the real
daemon over zenoh, the sim in lockstep behind it, rob1's force from the sim's Net F/T box. The
sim's tool really weighs 1.3 kg with its centre of mass 30 mm off the configured 1.0 kg at
(0, 0, 80) mm ([sim.tool_truth]); the daemon finds it, uses it, reports and writes it."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.service.analysis.telemetry import read_recording
from forceplan.service.processes import free_udp_port
from forceplan.service.remote.client import ControlClient

from .processes import CONFIGS, REPO, running_cell
from .zenoh_procs import free_port, spawn, stop

pytestmark = pytest.mark.integration

TRUE_MASS = 1.3
TRUE_COM = np.array([0.018, -0.024, 0.08])  # 30 mm off the configured (0, 0, 0.08) m
NOISE = 0.05  # N, [sim.ft].noise_force_std


def _config(tmp_path: Path) -> Path:
    text = (CONFIGS / "exp1_rigid_circle_netft.toml").read_text()
    urdf = (CONFIGS / "robots" / "irb2400.urdf").resolve()
    text = text.replace('urdf = "robots/irb2400.urdf"', f'urdf = "{urdf}"')
    text = text.replace("port = 49152", f"port = {free_udp_port()}")
    # The robot-feedback watchdog waits in wall time; in lockstep on a loaded machine the sim
    # can stall longer than 0.5 s between cycles, which is not what this test is about.
    text = text.replace("feedback_timeout = 0.5", "feedback_timeout = 3.0")
    text = text.replace("duration = 60.0", "duration = 60.0\nautostart = false")
    text += f"\n[sim.tool_truth]\nmass = {TRUE_MASS}\ncom_xyz = {TRUE_COM.tolist()}\n"
    path = tmp_path / "exp1_netft_heavy_tool.toml"
    path.write_text(text)
    return path


def _client(endpoint: str, *args: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "forceplan.service.cli", "client", "--connect", endpoint]
    return subprocess.run([*command, *args], cwd=REPO, capture_output=True, text=True, timeout=60)


def _wait_for_load(client: ControlClient, timeout: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        reply = client.status()
        arm = reply["status"]["arms"]["rob1"] if reply["ok"] else {}
        assert arm.get("state") != "fault", arm.get("fault")
        if arm.get("load") is not None and arm["state"] == "idle":
            return dict(arm["load"])
        time.sleep(0.2)
    pytest.fail("no load identified in time")


@pytest.mark.timeout(400)
def test_identify_load_on_the_sim_finds_the_true_tool(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = spawn(["forceplan.service.cli", "router", "--listen", endpoint])
    out = tmp_path / "run"
    try:
        daemon_args = ["--zenoh-connect", endpoint]
        with (
            running_cell(
                _config(tmp_path), out, exit_when_done=False, daemon_args=daemon_args
            ) as cell,
            open_session(SessionSettings(connect=(endpoint,))) as session,
        ):
            client = ControlClient(session, "cell1")
            time.sleep(1.0)  # idle a moment: the reading with the configured tool
            steep = _client(endpoint, "identify-load", "--tilt", "1.5")
            assert steep.returncode == 1 and "tilt must be between" in steep.stdout
            accepted = _client(endpoint, "identify-load")
            assert accepted.returncode == 0, accepted.stdout + accepted.stderr
            busy = client.call("start", {})
            assert not busy["ok"] and "busy (identify)" in busy["error"], busy
            load = _wait_for_load(client, timeout=300.0)
            time.sleep(1.5)  # at rest with the identified load
            cell.daemon.send_signal(signal.SIGTERM)
            assert cell.daemon.wait(timeout=60) == 0  # idle, nothing faulted
    finally:
        stop(router)

    assert load["mass"] == pytest.approx(TRUE_MASS, rel=0.02), load
    assert np.linalg.norm(np.array(load["com"]) - TRUE_COM) < 0.002, load
    assert load["residual_force_rms"] < 0.05 and load["condition"] < 10.0
    assert load["tilt"] == pytest.approx(math.radians(35.0))
    assert load["check_force_before"] > 1.0  # the configured tool leaves newtons
    assert load["check_force_after"] < NOISE  # the identified one: within the noise

    recording = read_recording(out / "run.mcap")
    events = [(e.t, e.kind, e.detail) for e in recording.events if e.arm == "rob1"]
    kinds = [kind for _, kind, _ in events]
    # (a shutdown's "idle->done" may follow: the daemon is stopped once the result is read)
    i = kinds.index("idle->identify")
    assert kinds[i : i + 3] == ["idle->identify", "identify->idle", "load_identified"], kinds
    t_begin, t_end = events[i][0], events[i + 1][0]
    assert events[i + 1][2].startswith("load identified: 1.3")  # the transition's reason
    print(f"identified {load} in {t_end - t_begin:.1f} s of robot time")
    table = recording.cycles["rob1"]
    before = (table.t > t_begin - 0.5) & (table.t < t_begin)
    after = table.t > t_end + 0.2
    assert before.sum() > 50 and after.sum() > 100
    offset_before = float(np.linalg.norm(table.f[before].mean(axis=0)))
    offset_after = float(np.linalg.norm(table.f[after].mean(axis=0)))
    spread_after = float(table.f[after].std(axis=0).max())
    assert offset_before > 1.0  # configured tool, no tare: the tool's error and the bias
    assert offset_after < 0.5 * NOISE  # back within the noise...
    assert spread_after < NOISE  # ...which is all that is left
    print(
        f"free-space force: offset {offset_before:.3f} N before, {offset_after:.4f} N after "
        f"(spread {spread_after:.4f} N std)"
    )

    tool = tomllib.loads((out / "load_ident.toml").read_text())["cell"]["tool"]
    assert tool["mass"] == pytest.approx(load["mass"], abs=1e-4)
    assert tool["tcp_xyz"] == [0.0, 0.0, 0.2]  # the rest of [cell.tool] as configured
    log = (out / "daemon.log").read_text()
    assert "load identified: 1.3" in log and "Traceback" not in log
