"""`python -m sim_robot CONFIG [--lockstep] [--seed N] [--sensor HOST:PORT] [--duration S]
[--truth DIR] [--ideal-world]`.

Serves the cell of an experiment file as a simulated closed ABB controller. Prints what it
serves and where, then one line `READY` once its sockets are up; exits 0 on SIGINT/SIGTERM or
after `--duration` simulated seconds. `--sensor` overrides the sensor address of the first arm;
arm i then uses PORT + i. `--truth DIR`: write the ground truth (sim_robot/truth_log.py) there
on the way out. `--ideal-world`: the world as `[cell]` draws it, whatever `[sim.truth]` says.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from forceplan.adapters.cellfile import ConfigError
from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.config import load_config
from forceplan.sim_robot.netft_server import NetFtServer
from forceplan.sim_robot.runner import Stopper, run
from forceplan.sim_robot.transport import Endpoint, TransportError, open_transport
from forceplan.sim_robot.truth_log import TruthRecorder


def _endpoint(text: str) -> Endpoint:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return Endpoint(host, int(port))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sim_robot", description=__doc__.split("\n")[0])
    p.add_argument("config", help="experiment file (TOML) with [cell] and [sim]")
    p.add_argument("--lockstep", action="store_true", help="advance after each reply")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: [sim].seed)")
    p.add_argument("--sensor", type=_endpoint, default=None, help="HOST:PORT of arm 1's sensor")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds, then exit")
    p.add_argument("--transport", default="egm", help="robot-side transport (default: egm)")
    p.add_argument("--truth", type=Path, default=None, help="folder for the ground truth files")
    p.add_argument(
        "--ideal-world", action="store_true", help="no [sim.truth] errors and no EGM dead time"
    )
    p.add_argument("--log-level", default="WARNING")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr)
    try:
        cfg, urdf = load_config(args.config)
    except ConfigError as exc:
        print(f"sim_robot: {exc}", file=sys.stderr)
        return 2
    if args.sensor is not None:
        sensors = [
            Endpoint(args.sensor.host, args.sensor.port + i) for i in range(len(cfg.cell.arms))
        ]
    else:
        sensors = [Endpoint(cfg.sim.sensor_host, a.egm_port) for a in cfg.cell.arms]
    cell = Cell(cfg, str(urdf), seed=args.seed, ideal=args.ideal_world)
    recorder = TruthRecorder(cell) if args.truth is not None else None
    cell.recorder = recorder
    try:
        boxes = NetFtServer(cell, seed=args.seed)  # the arms' Net F/T boxes, if any enabled
    except (ConfigError, OSError) as exc:
        print(f"sim_robot: {exc}", file=sys.stderr)
        return 2
    try:
        transport = open_transport(args.transport, cfg, sensors)
    except (TransportError, OSError) as exc:
        boxes.close()
        print(f"sim_robot: {exc}", file=sys.stderr)
        return 2
    stopper = Stopper()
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
        stats = run(
            cell,
            transport,
            lockstep=args.lockstep,
            duration_s=args.duration,
            stopper=stopper,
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
    rej = {a.name: a.motion.rejected for a in cell.arms if a.motion.rejected}
    print(
        f"sim_robot: stopped after {stats.cycles} cycles ({cell.t:.3f} s simulated,"
        f" {stats.wall_s:.3f} s wall), overruns {stats.overruns},"
        f" busy {stats.busy_s:.3f} s, lockstep timeouts {stats.lockstep_timeouts}, drops {drops},"
        f" rejected {rej}",
        flush=True,
    )
    return 0
