"""`forceplan demo`: the sim and the daemon as two processes over loopback, then the table.

The daemon binds a free UDP port; the sim is pointed at it with `--sensor`. Both log into the
run folder; the daemon's JSON progress lines drive a progress bar.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from service.processes import drain_into, free_udp_port, stop_process, wait_ready
from service.report import print_report, report

REPO_ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = {"exp1": REPO_ROOT / "configs" / "exp1_rigid_circle.toml"}


@dataclass(frozen=True)
class DemoOptions:
    experiment: str = "exp1"
    fast: bool = False
    outer_rate_hz: float | None = None
    out_dir: Path | None = None
    transport: str = "egm"
    seed: int = 1


def run_demo(options: DemoOptions, console: Console | None = None) -> int:
    console = console or Console()
    config = EXPERIMENTS[options.experiment]
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out_dir = options.out_dir or REPO_ROOT / "runs" / stamp
    out_dir.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    python = sys.executable
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    daemon_cmd = [python, "-m", "service.cli", "run", str(config), "--out", str(out_dir)]
    daemon_cmd += ["--port", str(port), "--exit-when-done", "--progress-json"]
    daemon_cmd += ["--transport", options.transport]
    if options.outer_rate_hz is not None:
        daemon_cmd += ["--rate", str(options.outer_rate_hz)]
    sim_cmd = [python, "-m", "service.cli", "sim", str(config), "--seed", str(options.seed)]
    sim_cmd += ["--sensor", f"127.0.0.1:{port}"]
    if options.transport != "egm":
        sim_cmd += ["--transport", options.transport]
    if options.fast:
        sim_cmd.append("--lockstep")

    console.print(
        f"[bold]forceplan demo {options.experiment}[/] — sim "
        f"({'lockstep' if options.fast else 'real time'}) and daemon over "
        f"{options.transport} on 127.0.0.1:{port}; output in {out_dir}"
    )
    daemon: subprocess.Popen[str] | None = None
    sim: subprocess.Popen[str] | None = None
    with open(out_dir / "daemon.log", "w") as daemon_log, open(out_dir / "sim.log", "w") as sim_log:
        try:
            daemon = subprocess.Popen(
                daemon_cmd,
                stdout=subprocess.PIPE,
                stderr=daemon_log,
                text=True,
                env=env,
                cwd=REPO_ROOT,
            )
            wait_ready(daemon, "the daemon", daemon_log)
            sim = subprocess.Popen(
                sim_cmd,
                stdout=subprocess.PIPE,
                stderr=sim_log,
                text=True,
                env=env,
                cwd=REPO_ROOT,
            )
            wait_ready(sim, "the sim", sim_log)
            drain_into(sim.stdout, sim_log)
            code = _follow(daemon, sim, console)
        finally:
            stop_process(sim)
            stop_process(daemon)
    if code != 0:
        console.print(f"[red]the daemon ended with code {code}[/] (see {out_dir / 'daemon.log'})")
    result = report(out_dir / "run.mcap", out_dir)
    print_report(result, console)
    console.print(f"metrics: {out_dir / 'metrics.json'}; recording: {out_dir / 'run.mcap'}")
    return code


def _follow(daemon: subprocess.Popen[str], sim: subprocess.Popen[str], console: Console) -> int:
    assert daemon.stdout is not None
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=False) as progress:
        bar = progress.add_task("task", total=1.0, status="waiting for the robot")
        for line in daemon.stdout:
            try:
                message = json.loads(line)
            except json.JSONDecodeError:
                continue
            arms = message.get("progress", {})
            duration = float(message.get("duration", 1.0))
            for name, arm in arms.items():
                done = min(float(arm["task_t"]) / duration, 1.0)
                if arm["state"] in ("retract", "done"):
                    done = 1.0
                status = f"{name}: {arm['state']}, t={arm['t']:.1f} s, F={arm['force']:.2f} N"
                progress.update(bar, completed=done, status=status)
            if sim.poll() is not None:
                console.print(f"[red]the sim exited early with code {sim.returncode}[/]")
                daemon.send_signal(signal.SIGTERM)
                break
    return daemon.wait()
