"""`forceplan sim CONFIG [--lockstep] [--seed N] [--sensor HOST:PORT] [--duration S]
[--truth DIR] [--ideal-world] [--stats FILE]`.

Serves the cell of an experiment file as a simulated closed ABB controller. Prints what it
serves and where, then one line `READY` once its sockets are up; exits 0 on SIGINT/SIGTERM or
after `--duration` simulated seconds. `--sensor` overrides the sensor address of the first arm;
arm i then uses PORT + i. `--truth DIR`: write the ground truth (sim_robot/truth_log.py) there
on the way out. `--ideal-world`: the world as `[cell]` draws it, whatever `[sim.truth]` says.
`--stats FILE` writes the robot-side reply statistics at exit (`sim_robot.reply_stats`):
`{"arms": {name: {"cycles", "replies", "missed_replies", "reply_latency_us": {"p50", "p99",
"p999", "max"}}}}`. Also runnable alone: `python -m forceplan.sim_robot CONFIG`.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from forceplan import __version__
from forceplan.service import flags
from forceplan.service.errors import OneLineParser, UserError, guard

if TYPE_CHECKING:  # heavy (pinocchio): imported when the sim runs, not for --help
    from forceplan.sim_robot.cell import Cell
    from forceplan.sim_robot.netft_server import NetFtServer
    from forceplan.sim_robot.transport import RobotTransport
    from forceplan.sim_robot.truth_log import TruthRecorder

PROG = "forceplan sim"
TRANSPORTS = ("egm", "zenoh")  # sim_robot/transport.py's registry
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The sim's options, shared by `forceplan sim` and `python -m forceplan.sim_robot`."""
    flags.add_options(
        p,
        {
            "config": "experiment file (TOML) with [cell] and [sim]",
            "--lockstep": flags.switch(
                "advance one 4 ms cycle after each reply of the daemon (faster than real time)"
            ),
            "--seed": "sensor-noise seed (default: [sim].seed)",
            "--sensor": "where arm 1's EGM sensor (the daemon) listens, arm i on PORT+i-1 "
            "(default: [sim].sensor_host and [cell.arms].egm_port)",
            "--duration": "exit after S simulated seconds (default: run until SIGINT/SIGTERM)",
            "--transport": flags.option(
                "robot-side transport (default egm)", choices=TRANSPORTS, default="egm"
            ),
            "--truth": "folder for the sim's ground-truth files, written on the way out",
            "--ideal-world": flags.switch(
                "the world as [cell] draws it: no [sim.truth] errors and no EGM dead time"
            ),
            "--stats": "write the robot-side reply statistics (JSON) at exit",
            "--log-level": flags.option(
                "stderr log level (default WARNING: session changes and stops)",
                type=str.upper,
                choices=LOG_LEVELS,
                default="WARNING",
            ),
        },
    )


def run(args: argparse.Namespace) -> int:
    """Serve the cell until stopped (`args` from `add_arguments`)."""
    level = "DEBUG" if getattr(args, "verbose", False) else args.log_level
    logging.basicConfig(level=level, stream=sys.stderr, force=True)
    from forceplan.sim_robot.cell import Cell
    from forceplan.sim_robot.config import load_config
    from forceplan.sim_robot.netft_server import NetFtServer
    from forceplan.sim_robot.transport import Endpoint, TransportError, open_transport
    from forceplan.sim_robot.truth_log import TruthRecorder

    cfg, urdf = load_config(args.config)
    _warn_if_daemon_part_broken(args.config)
    if args.sensor is not None:
        host, port = args.sensor
        sensors = [Endpoint(host, port + i) for i in range(len(cfg.cell.arms))]
    else:
        sensors = [Endpoint(cfg.sim.sensor_host, a.egm_port) for a in cfg.cell.arms]
    cell = Cell(cfg, str(urdf), seed=args.seed, ideal=args.ideal_world)
    recorder = TruthRecorder(cell) if args.truth is not None else None
    cell.recorder = recorder
    boxes = NetFtServer(cell, seed=args.seed)  # the arms' Net F/T boxes, if any enabled
    try:
        transport = open_transport(args.transport, cfg, sensors)
    except TransportError as exc:
        boxes.close()
        raise UserError(str(exc)) from exc
    except OSError:
        boxes.close()
        raise
    return _serve(args, cell, transport, boxes, recorder)


def _serve(
    args: argparse.Namespace,
    cell: Cell,
    transport: RobotTransport,
    boxes: NetFtServer,
    recorder: TruthRecorder | None,
) -> int:
    from forceplan.sim_robot.reply_stats import ReplyStats
    from forceplan.sim_robot.runner import Stopper
    from forceplan.sim_robot.runner import run as run_cell

    cfg = cell.cfg
    stopper = Stopper()
    # In lockstep every gap is short (the sim goes on when the reply is in): no late sends.
    replies = ReplyStats([a.name for a in cfg.cell.arms], 0.0 if args.lockstep else cell.cycle_s)
    try:
        mode = "lockstep" if args.lockstep else "real time"
        seed = cfg.sim.seed if args.seed is None else args.seed
        world = "ideal world" if not cell.truth.enabled else "real world ([sim.truth])"
        print(
            f"sim_robot: cell {cfg.cell.name}, {len(cell.arms)} arm(s),"
            f" cycle {cfg.sim.cycle_ms} ms,"
            f" physics {cfg.sim.physics_hz} Hz, {mode}, seed {seed}, transport {args.transport},"
            f" {world}, EGM dead time {cell.truth.egm_dead_time_s * 1e3:.0f} ms"
        )
        for line in [*transport.describe(), *boxes.describe()]:
            print(f"sim_robot: {line}")
        print("READY", flush=True)
        stats = run_cell(
            cell,
            transport,
            lockstep=args.lockstep,
            duration_s=args.duration,
            stopper=stopper,
            replies=replies,
            on_cycle=boxes.after_cycle if boxes.boxes else None,
        )
    finally:
        stopper.close()
        drops = dict(transport.drops + boxes.drops)
        transport.close()
        boxes.close()
        if recorder is not None and args.truth is not None:
            recorder.save(args.truth, cell)
            print(f"sim_robot: ground truth in {args.truth}", flush=True)
    summary = replies.summary()
    if args.stats is not None:
        _write_json(args.stats, summary)
    missed = {name: arm["missed_replies"] for name, arm in summary["arms"].items()}
    rej = {a.name: a.motion.rejected for a in cell.arms if a.motion.rejected}
    print(
        f"sim_robot: stopped after {stats.cycles} cycles ({cell.t:.3f} s simulated,"
        f" {stats.wall_s:.3f} s wall), overruns {stats.overruns},"
        f" busy {stats.busy_s:.3f} s, lockstep timeouts {stats.lockstep_timeouts}, drops {drops},"
        f" rejected {rej}, missed replies {missed}",
        flush=True,
    )
    return 0


def _write_json(path: Path, data: object) -> None:
    """Whole or not at all: a reader never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def _warn_if_daemon_part_broken(path: Path) -> None:
    """The sim only needs [cell] and [sim]; a broken daemon part is worth a warning, no more."""
    from forceplan.service.config import ConfigError, load_experiment

    try:
        load_experiment(path)
    except ConfigError as exc:
        message = " ".join(str(exc).split())
        print(f"{PROG}: warning: the daemon will refuse this file: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"forceplan {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error, not only its line"
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    return guard(PROG, lambda: run(args), debug=args.debug)
