"""Every mistake a user can make on the command line is one line on stderr, exit code 2.

Each case runs the real `forceplan` command in its own process (issue 14's list), and checks
that stderr is exactly one line naming the cause, with no traceback; `--debug` shows it.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from forceplan.service.analysis.telemetry import Recorder
from forceplan.service.processes import free_udp_port
from forceplan.service.rundir import claim_run_dir

from .processes import CONFIGS, REPO

pytestmark = pytest.mark.integration

EXP1 = CONFIGS / "exp1_rigid_circle.toml"
URDF = (CONFIGS / "robots" / "irb2400.urdf").resolve()


def forceplan(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "forceplan.service.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _edited(tmp: Path, name: str, old: str, new: str) -> Path:
    """A copy of exp1 with one edit (and the URDF path made absolute)."""
    text = EXP1.read_text().replace('urdf = "robots/irb2400.urdf"', f'urdf = "{URDF}"')
    assert old in text, old
    path = tmp / name
    path.write_text(text.replace(old, new))
    return path


@pytest.fixture
def udp_port_in_use() -> Iterator[int]:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        yield int(sock.getsockname()[1])


Case = Callable[[Path], list[str]]


def _recording_without_cycles(tmp: Path) -> Path:
    path = tmp / "empty.mcap"
    with Recorder(path, meta={"experiment": "exp1", "outer_rate_hz": 25.0}):
        pass
    return path


CASES: dict[str, tuple[Case, str]] = {
    "run --rate 33": (
        lambda t: ["run", str(EXP1), "--rate", "33", "--out", str(t / "o")],
        "must divide the robot's 250 Hz",
    ),
    "rate 33 in the file": (
        lambda t: ["run", str(_edited(t, "r.toml", "rate_hz = 25.0", "rate_hz = 33.0"))],
        "controller.outer_rate_hz",
    ),
    "run --transport udp": (
        lambda t: ["run", str(EXP1), "--transport", "udp"],
        "invalid choice: 'udp'",
    ),
    "transport udp in the file": (
        lambda t: ["run", str(_edited(t, "t.toml", 'transport = "egm"', 'transport = "udp"'))],
        "unknown robot link 'udp'",
    ),
    "misspelt key": (
        lambda t: ["run", str(_edited(t, "k.toml", "max_force =", "max_forse ="))],
        "safety.max_forse",
    ),
    "config missing": (lambda t: ["run", str(t / "nope.toml")], "no such file"),
    "URDF missing (daemon)": (
        lambda t: ["run", str(_edited(t, "u.toml", str(URDF), str(t / "missing.urdf")))],
        "cell.urdf: no such file",
    ),
    "URDF missing (sim)": (
        lambda t: ["sim", str(_edited(t, "u.toml", str(URDF), str(t / "missing.urdf")))],
        "cell.urdf: no such file",
    ),
    "sim --transport udp": (
        lambda t: ["sim", str(EXP1), "--transport", "udp"],
        "invalid choice: 'udp'",
    ),
    "report: file missing": (lambda t: ["report", str(t / "run.mcap")], "no such file"),
    "report: not MCAP": (lambda t: ["report", str(EXP1)], "not an MCAP recording"),
    "report: no cycles": (
        lambda t: ["report", str(_recording_without_cycles(t))],
        "no robot cycles recorded",
    ),
    "demo --config BAD": (
        lambda t: ["demo", "--config", str(_edited(t, "b.toml", "max_force =", "max_forse ="))],
        "safety.max_forse: Extra inputs are not permitted",
    ),
    "client without a router": (
        lambda t: ["client", "--connect", "tcp/127.0.0.1:9", "status"],
        "forceplan router",
    ),
    "daemon without its router": (
        lambda t: [
            *("run", str(EXP1), "--port", str(free_udp_port())),
            *("--zenoh-connect", "tcp/127.0.0.1:9"),
        ],
        "cannot reach a zenoh router",
    ),
    "set-force without a number": (
        lambda t: ["client", "set-force", "lots"],
        "expected a number",
    ),
}


@pytest.mark.timeout(180)
@pytest.mark.parametrize("name", list(CASES))
def test_a_users_mistake_is_one_line(name: str, tmp_path: Path) -> None:
    make_args, cause = CASES[name]
    result = forceplan(*make_args(tmp_path))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert lines[0].startswith("forceplan "), lines[0]
    assert cause in lines[0], lines[0]
    assert ".rs:" not in lines[0]  # no library internals (zenoh's Rust source paths)
    assert not (tmp_path / "o").exists()  # a run that never started leaves no folder


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    ("settings", "cause"),
    [
        ({"FORCEPLAN_RT_BUSY_POLL": "spin"}, "FORCEPLAN_RT_BUSY_POLL must be 0 or 1"),
        (
            {"FORCEPLAN_RT_BUSY_POLL": "1", "FORCEPLAN_RT_PRIORITY": "50"},
            "FORCEPLAN_RT_BUSY_POLL=1 with FORCEPLAN_RT_PRIORITY",
        ),
    ],
)
def test_bad_real_time_settings_stop_the_daemon_before_it_opens_anything(
    settings: dict[str, str], cause: str, tmp_path: Path
) -> None:
    out = tmp_path / "o"
    result = subprocess.run(
        [sys.executable, "-m", "forceplan.service.cli", "run", str(EXP1), "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **settings},
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, result.stderr
    assert cause in result.stderr
    assert not out.exists()


@pytest.mark.timeout(120)
def test_a_second_daemon_on_a_port_in_use(udp_port_in_use: int, tmp_path: Path) -> None:
    out = tmp_path / "second"
    result = forceplan("run", str(EXP1), "--port", str(udp_port_in_use), "--out", str(out))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert f"127.0.0.1:{udp_port_in_use}" in result.stderr
    assert "address already in use" in result.stderr
    assert not out.exists()


@pytest.mark.timeout(120)
def test_an_out_folder_in_use_or_filled_is_refused(tmp_path: Path) -> None:
    busy = tmp_path / "busy"
    with claim_run_dir(busy):  # another run holds it
        result = forceplan("run", str(EXP1), "--port", str(free_udp_port()), "--out", str(busy))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "is in use by another run" in result.stderr
    filled = tmp_path / "filled"
    filled.mkdir()
    (filled / "run.mcap").write_bytes(b"an earlier run")
    result = forceplan("demo", "--out", str(filled))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "already holds a run" in result.stderr
    assert (filled / "run.mcap").read_bytes() == b"an earlier run"


@pytest.mark.timeout(120)
def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    result = forceplan("--debug", "report", str(EXP1))
    assert result.returncode == 2
    assert "Traceback" in result.stderr
    assert result.stderr.splitlines()[-1].startswith("forceplan report: ")


@pytest.mark.timeout(120)
def test_the_sim_runs_on_its_own_parts_and_warns_of_the_daemons(tmp_path: Path) -> None:
    broken = _edited(tmp_path, "b.toml", "max_force =", "max_forse =")
    result = forceplan("sim", str(broken), "--duration", "0.2")
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert warnings == [
        f"forceplan sim: warning: the daemon will refuse this file: {broken.resolve()}: "
        "safety.max_forse: Extra inputs are not permitted"
    ]
    assert "READY" in result.stdout
