"""`forceplan` command line: run, sim, demo, report (and client/router when zenoh is there)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from forceplan.service.config import ConfigError, load_experiment


def _run(args: argparse.Namespace) -> int:
    from forceplan.service.runtime.daemon import DaemonOptions, run_daemon

    config = load_experiment(args.config)
    options = DaemonOptions(
        out_dir=Path(args.out) if args.out else _default_run_dir(config.experiment),
        transport=args.transport,
        port=args.port,
        exit_when_done=args.exit_when_done,
        progress_json=args.progress_json,
        outer_rate_hz=args.rate,
        zenoh_connect=tuple(args.zenoh_connect),
        zenoh_config=Path(args.zenoh_config) if args.zenoh_config else None,
        state_decimation=args.decimation,
    )
    return run_daemon(config, options)


def _default_run_dir(experiment: str) -> Path:
    from datetime import datetime

    return Path("runs") / f"{datetime.now():%Y%m%d-%H%M%S}-{experiment}"


def _sim(args: argparse.Namespace, rest: list[str]) -> int:
    from forceplan.sim_robot.cli import main as sim_main

    return int(sim_main(rest))


def _demo(args: argparse.Namespace) -> int:
    from forceplan.service.demo import DemoOptions, run_demo

    return run_demo(
        DemoOptions(
            experiment=args.experiment,
            fast=args.fast,
            outer_rate_hz=args.rate,
            out_dir=Path(args.out) if args.out else None,
            transport=args.transport,
            seed=args.seed,
            config=Path(args.config) if args.config else None,
        )
    )


def _report(args: argparse.Namespace) -> int:
    from rich.console import Console

    from forceplan.service.analysis.report import print_report, report

    result = report(Path(args.recording), Path(args.out) if args.out else None)
    print_report(result, Console())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="forceplan", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run the controller daemon")
    run.add_argument("config", help="experiment file (TOML)")
    run.add_argument("--out", help="folder for the recording (default runs/<time>-<experiment>)")
    run.add_argument("--transport", help="robot link: egm (default from config) or zenoh")
    run.add_argument("--port", type=int, help="override the first arm's EGM port")
    run.add_argument("--rate", type=float, help="outer-loop rate, Hz (divides 250)")
    run.add_argument("--exit-when-done", action="store_true", help="exit when the task ends")
    run.add_argument("--progress-json", action="store_true", help="print progress as JSON")
    run.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="serve commands and publish state through this zenoh router (tcp/HOST:PORT)",
    )
    run.add_argument("--zenoh-config", help="zenoh json5 (credentials, TLS) for the daemon")
    run.add_argument("--decimation", type=int, default=1, help="publish every Nth state")
    run.set_defaults(handler=_run)

    sim = sub.add_parser(
        "sim", help="run the simulated robot (forceplan sim CONFIG --help for its options)"
    )
    sim.set_defaults(handler=None)

    demo = sub.add_parser("demo", help="run an experiment: sim and daemon as two processes")
    demo.add_argument("experiment", nargs="?", default="exp1", choices=["exp1"])
    demo.add_argument("--fast", action="store_true", help="sim in lockstep (faster than real time)")
    demo.add_argument("--rate", type=float, default=None, help="outer-loop rate, Hz")
    demo.add_argument("--out", help="output folder (default runs/<timestamp>)")
    demo.add_argument("--transport", default="egm", help="robot link: egm or zenoh")
    demo.add_argument("--seed", type=int, default=1, help="sim noise seed")
    demo.add_argument("--config", help="run this experiment file instead of the built-in one")
    demo.set_defaults(handler=_demo)

    report = sub.add_parser("report", help="recompute the table and plots from a recording")
    report.add_argument("recording", help="RUN.mcap")
    report.add_argument("--out", help="output folder (default: the recording's)")
    report.set_defaults(handler=_report)

    try:
        from forceplan.service.remote.cli_zenoh import add_subcommands
    except ImportError:
        pass
    else:
        add_subcommands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    # `sim` hands everything after it to the sim's own parser.
    if "sim" in argv and argv[: argv.index("sim")] in ([], ["-v"], ["--verbose"]):
        index = argv.index("sim")
        _setup_logging("-v" in argv[:index] or "--verbose" in argv[:index])
        return _sim(argparse.Namespace(), argv[index + 1 :])
    args = parser.parse_args(argv)
    _setup_logging(args.verbose)
    try:
        return int(args.handler(args))
    except ConfigError as exc:
        print(f"forceplan: {exc}", file=sys.stderr)
        return 2


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


if __name__ == "__main__":
    sys.exit(main())
