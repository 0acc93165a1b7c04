"""`forceplan demo`: the sim and the daemon as two processes over loopback, then the table.

The daemon binds a free UDP port; the sim is pointed at it with `--sensor`. Both log into the
run folder; the daemon's JSON progress lines drive a progress bar.
"""

from __future__ import annotations

import json
import signal
import subprocess
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from forceplan import CONFIGS
from forceplan.service.analysis.report import print_report, report
from forceplan.service.processes import running_cell

EXPERIMENTS = {"exp1": CONFIGS / "exp1_rigid_circle.toml"}


@dataclass(frozen=True)
class DemoOptions:
    experiment: str = "exp1"
    fast: bool = False
    outer_rate_hz: float | None = None
    out_dir: Path | None = None
    transport: str = "egm"
    seed: int = 1
    config: Path | None = None  # an experiment file of the same kind, instead of the built-in


def run_demo(options: DemoOptions, console: Console | None = None) -> int:
    console = console or Console()
    config = options.config or EXPERIMENTS[options.experiment]
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out_dir = options.out_dir or Path.cwd() / "runs" / stamp
    out_dir.mkdir(parents=True, exist_ok=True)
    console.print(
        f"[bold]forceplan demo {options.experiment}[/] — sim "
        f"({'lockstep' if options.fast else 'real time'}) and daemon over "
        f"{options.transport} on loopback; output in {out_dir}"
    )
    with running_cell(
        config,
        out_dir,
        lockstep=options.fast,
        rate=options.outer_rate_hz,
        transport=options.transport,
        seed=options.seed,
        sim_args=("--truth", str(out_dir)),  # the sim's ground truth beside the recording
    ) as cell:
        code = _follow(cell.daemon, cell.sim, console)
    if code != 0:
        console.print(f"[red]the daemon ended with code {code}[/] (see {out_dir / 'daemon.log'})")
    result = report(out_dir / "run.mcap", out_dir)
    print_report(result, console)
    console.print(f"recording: {out_dir / 'run.mcap'}; logs: {out_dir}/daemon.log, sim.log")
    console.print(f"the sim's ground truth (never read by the service): {out_dir}/sim_truth.*")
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
