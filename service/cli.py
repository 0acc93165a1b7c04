"""forceplan: force control for closed industrial robot controllers (daemon, sim, tools).

A mistake in a file or a flag is one line on stderr with exit code 2 (--debug: the traceback).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from forceplan import __version__
from forceplan.service import flags
from forceplan.service.errors import OneLineParser, guard

if TYPE_CHECKING:
    Subparsers = argparse._SubParsersAction[OneLineParser]


def _run(args: argparse.Namespace) -> int:
    """run the controller daemon (the EGM sensor side) for an experiment file

    Run the controller daemon: it waits for the robot, runs the file's task and records every
    robot cycle into OUT/run.mcap.
    """
    from forceplan.service import preflight
    from forceplan.service.rundir import claim_run_dir
    from forceplan.service.runtime.daemon import DaemonOptions, run_daemon

    config = preflight.check_daemon_part(args.config, transport=args.transport)
    preflight.check_ports_free(config, args.transport, args.port)
    preflight.check_router(tuple(args.zenoh_connect), args.zenoh_config)
    out_dir = args.out or _default_run_dir(config.experiment)
    with claim_run_dir(out_dir, purpose="run") as run_dir:
        options = DaemonOptions(
            out_dir=out_dir,
            transport=args.transport,
            port=args.port,
            exit_when_done=args.exit_when_done,
            progress_json=args.progress_json,
            outer_rate_hz=args.rate,
            feedback_timeout_s=args.feedback_timeout,
            zenoh_connect=tuple(args.zenoh_connect),
            zenoh_config=args.zenoh_config,
            state_decimation=args.decimation,
        )
        code = run_daemon(config, options)
        run_dir.keep_if_started()
        return code


def _default_run_dir(experiment: str) -> Path:
    from datetime import datetime

    return Path("runs") / f"{datetime.now():%Y%m%d-%H%M%S}-{experiment}"


def _sim(args: argparse.Namespace) -> int:
    """run the simulated robot (the EGM robot side) for an experiment file

    Serve the cell of an experiment file as a simulated closed ABB controller.
    """
    from forceplan.sim_robot.cli import run as run_sim

    return run_sim(args)


def _demo(args: argparse.Namespace) -> int:
    """run an experiment: the sim and the daemon as two processes, then the table

    Start the daemon and the simulated robot on loopback, follow the task, then print the
    indexes beside the paper's Table 1.
    """
    from forceplan.service.demo import DemoOptions, run_demo

    return run_demo(
        DemoOptions(
            experiment=args.experiment,
            fast=args.fast,
            outer_rate_hz=args.rate,
            out_dir=args.out,
            transport=args.transport,
            seed=args.seed,
            config=args.config,
            debug=args.debug,
        )
    )


def _report(args: argparse.Namespace) -> int:
    """recompute the table, metrics.json and plots from a recording

    Read a recording (also one cut short by a crash) and write metrics.json and the plots.
    """

    from rich.console import Console

    from forceplan.service.analysis.report import print_report, report, report_folder

    out = report_folder(args.recording, args.out, overwrite=args.overwrite)
    result = report(args.recording, out)
    print_report(result, Console())
    return 0


def common_options() -> OneLineParser:
    """-v and --debug, accepted before or after a subcommand."""
    common = OneLineParser(add_help=False)
    common.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debug logging"
    )
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show the traceback of an error, not only its one-line message",
    )
    return common


def _add_run(sub: Subparsers, common: OneLineParser) -> None:
    run = flags.add_command(sub, "run", _run, [common])
    flags.add_options(
        run,
        {
            "config": "experiment file (TOML; [cell], [task], ...)",
            "--out": "folder for run.mcap and the logs, refused if another run uses or filled it "
            "(default runs/<time>-<experiment>)",
            "--transport": flags.option(
                "robot link (default: [controller].transport)", choices=flags.TRANSPORTS
            ),
            "--port": "UDP port of the first arm's EGM link, arm i on P+i "
            "(default: [cell.arms].egm_port)",
            "--rate": "outer (force/motion) loop rate in Hz, dividing the robot's 250 Hz "
            "(default: [controller].outer_rate_hz)",
            "--feedback-timeout": "robot-feedback watchdog in s "
            "(default: [safety].feedback_timeout); wider for a lockstep sim, whose world stops "
            "while a loaded machine stalls it",
            "--exit-when-done": flags.switch("exit when the task has ended (done or fault)"),
            "--progress-json": flags.switch(
                "print a JSON progress line on stdout every 0.5 s (the demo reads it)"
            ),
            "--zenoh-connect": flags.option(
                "serve commands and publish state through this zenoh router, e.g. "
                "tcp/127.0.0.1:7447 (repeatable)",
                action="append",
                default=[],
            ),
            "--zenoh-config": "zenoh json5 for the daemon's session (credentials, TLS)",
            "--decimation": flags.option(
                "publish every Nth robot cycle's state over zenoh (1: all, 250 Hz)", default=1
            ),
        },
    )


def _add_demo(sub: Subparsers, common: OneLineParser) -> None:
    demo = flags.add_command(sub, "demo", _demo, [common])
    flags.add_options(
        demo,
        {
            "experiment": flags.option(
                "the built-in experiment (exp1: the paper's circle on a rigid plane; exp2: two "
                "arms insert a part; exp3: two arms hold a basketball)",
                nargs="?",
                default="exp1",
                choices=["exp1", "exp2", "exp3"],
            ),
            "--fast": flags.switch("sim in lockstep with the daemon (faster than real time)"),
            "--rate": "outer-loop rate in Hz, dividing 250 (default: the file's, 25)",
            "--out": "output folder, refused if another run uses or filled it "
            "(default runs/<time>)",
            "--transport": flags.option(
                "robot link between the two processes (default egm)",
                choices=flags.TRANSPORTS,
                default="egm",
            ),
            "--seed": flags.option("sim noise seed (default 1)", default=1),
            "--config": "run this experiment file instead of the built-in one",
        },
    )


def _add_report(sub: Subparsers, common: OneLineParser) -> None:
    report = flags.add_command(sub, "report", _report, [common])
    flags.add_options(
        report,
        {
            "recording": "the run's run.mcap",
            "--out": "output folder (default: a new report-N folder beside the recording)",
            "--overwrite": flags.switch(
                "write into a folder that already holds a report (without --out: the run's own)"
            ),
        },
    )


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="forceplan", description=__doc__)
    parser.add_argument("--version", action="version", version=f"forceplan {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an error, not only its one-line message",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    common = common_options()
    _add_run(sub, common)
    from forceplan.sim_robot.cli import add_arguments as add_sim_arguments

    add_sim_arguments(flags.add_command(sub, "sim", _sim, [common]))
    _add_demo(sub, common)
    _add_report(sub, common)
    try:
        from forceplan.service.remote.cli_zenoh import add_subcommands
    except ImportError:
        pass
    else:
        add_subcommands(sub, parents=[common])
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.command != "sim":  # the sim sets up its own logging (--log-level)
        _setup_logging(args.verbose)
    return guard(f"forceplan {args.command}", lambda: int(args.handler(args)), debug=args.debug)


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


if __name__ == "__main__":
    sys.exit(main())
