"""`forceplan client ...` and `forceplan router`: subcommands registered by `service/cli.py`.

    forceplan client [--cell C] [--arm A] [--connect E] [--config F] status|start|stop|pause|
                     resume|tare|set-force N|load-task FILE|identify-load [--tilt RAD]|
                     watch [--duration S --count-only]
    forceplan router [--listen tcp/127.0.0.1:7447] [--config deploy/zenoh-router.json5]

Also runnable alone: `python -m forceplan.service.remote.cli_zenoh client status`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import zenoh

from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.adapters.zenoh.schemas import COMMAND_TABLE, Command
from forceplan.service.remote.client import ControlClient, StateWatcher, StreamStats

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_subcommands(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    client = subparsers.add_parser("client", help="command or watch a daemon over zenoh")
    client.add_argument("--cell", default="cell1")
    client.add_argument("--arm", default="rob1")
    client.add_argument("--connect", action="append", help=f"endpoint (default {DEFAULT_ENDPOINT})")
    client.add_argument("--config", help="zenoh json5 client config (credentials, TLS)")
    client.add_argument("--timeout", type=float, default=2.0, help="command reply timeout, s")
    actions = client.add_subparsers(dest="action", required=True)
    for command in COMMAND_TABLE:  # one subcommand per remote command, a positional per field
        action = actions.add_parser(command.cli_name, help=command.help)
        action.set_defaults(command=command)
        for field, info in command.request.model_fields.items():
            if field == "toml":  # the CLI reads the file; the wire carries its text
                action.add_argument("file", type=Path, help="experiment file (TOML)")
            elif info.is_required():
                action.add_argument(field, type=float, help=info.description)
            else:  # an optional field is an option, left out of the request when not given
                action.add_argument(f"--{field}", type=float, help=info.description)
    watch = actions.add_parser("watch", help="live view of force, position error and state")
    watch.add_argument("--duration", type=float, help="stop after S seconds")
    watch.add_argument("--count-only", action="store_true", help="print a JSON count summary")
    client.set_defaults(run=_run_client, handler=_run_client)

    router = subparsers.add_parser("router", help="run a zenoh router until SIGINT/SIGTERM")
    router.add_argument("--listen", action="append", help=f"endpoint (default {DEFAULT_ENDPOINT})")
    router.add_argument(
        "--config", help="zenoh json5 router config (e.g. deploy/zenoh-router.json5)"
    )
    router.add_argument(
        "--cfg",
        action="append",
        default=[],
        metavar="KEY:JSON",
        help="insert a value over the config, as zenohd --cfg (e.g. 'transport/link/tls:{...}')",
    )
    router.set_defaults(run=_run_router, handler=_run_router)


def _run_router(args: argparse.Namespace) -> int:
    from forceplan.service.remote.router import run_router

    listen = args.listen or ([] if args.config else [DEFAULT_ENDPOINT])
    overrides: dict[str, object] = {}
    for item in args.cfg:
        key, sep, value = item.partition(":")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            print(f"--cfg {item!r}: expected KEY:JSON ({exc})", file=sys.stderr)
            return 2
        if not sep or not key:
            print(f"--cfg {item!r}: expected KEY:JSON", file=sys.stderr)
            return 2
    try:
        return run_router(listen, args.config, overrides)
    except zenoh.ZError as exc:
        print(f"router failed: {exc}", file=sys.stderr)
        return 1


def _run_client(args: argparse.Namespace) -> int:
    connect = args.connect or ([] if args.config else [DEFAULT_ENDPOINT])
    settings = SessionSettings(mode="client", connect=connect, config_path=args.config)
    try:
        session = open_session(settings)
    except zenoh.ZError as exc:
        print(f"cannot reach zenoh at {', '.join(connect) or args.config}: {exc}", file=sys.stderr)
        return 2
    with session:
        if args.action == "watch":
            return _watch(session, args)
        return _command(ControlClient(session, args.cell), args)


def _command(client: ControlClient, args: argparse.Namespace) -> int:
    command: Command = args.command
    fields = {
        field: args.file.read_text() if field == "toml" else getattr(args, field)
        for field in command.request.model_fields
    }
    fields = {field: value for field, value in fields.items() if value is not None}
    reply = client.call(command.name, fields, timeout=args.timeout)
    print(json.dumps(reply, default=str))
    return 0 if reply.get("ok") else 1


def _watch(session: zenoh.Session, args: argparse.Namespace) -> int:
    deadline = None if args.duration is None else time.monotonic() + args.duration
    with StateWatcher(session, args.cell, args.arm) as watcher:
        try:
            if args.count_only:
                _sleep_until(deadline)
            else:
                _live_view(watcher, args, deadline)
        except KeyboardInterrupt:
            pass
        streams = watcher.snapshot()
        summary = {
            "arms": {arm: stats.summary() for arm, stats in streams.items()},
            "received": sum(s.received for s in streams.values()),
            "daemon_alive": watcher.daemon_alive(),
            "presence_events": len(watcher.presence_events),
        }
    if not args.count_only:
        print()  # the live table leaves the cursor on its last line
    print(json.dumps(summary))
    return 0


def _sleep_until(deadline: float | None) -> None:
    while deadline is None or time.monotonic() < deadline:
        time.sleep(0.1 if deadline is None else max(0.0, min(0.1, deadline - time.monotonic())))


def _live_view(watcher: StateWatcher, args: argparse.Namespace, deadline: float | None) -> None:
    from rich.live import Live

    with Live(_render(watcher, args), refresh_per_second=10, transient=False) as live:
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.1)
            live.update(_render(watcher, args))


def _render(watcher: StateWatcher, args: argparse.Namespace) -> Any:
    from rich.table import Table

    alive = "[green]up[/]" if watcher.daemon_alive() else "[red]down[/]"
    table = Table(title=f"forceplan {args.cell} — daemon {alive}")
    for column in ("arm", "state", "F_d,z N", "F_z N", "|x_d - x| mm", "recv", "lost"):
        table.add_column(column, justify="right")
    for arm, stats in sorted(watcher.snapshot().items()):
        table.add_row(arm, *_row(stats))
    return table


def _row(stats: StreamStats) -> list[str]:
    latest = stats.latest
    force = latest.get("force") or []
    fz = f"{force[2]:.2f}" if len(force) >= 3 else "-"
    desired = latest.get("force_desired") or []
    error = latest.get("position_error") or []
    e_mm = f"{1000.0 * sum(v * v for v in error) ** 0.5:.3f}" if error else "-"
    fd_text = f"{desired[2]:.2f}" if len(desired) >= 3 else "-"
    return [
        str(latest.get("state", "-")),
        fd_text,
        fz,
        e_mm,
        str(stats.received),
        str(stats.missing),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="forceplan")
    add_subcommands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    result: int = args.run(args)
    return result


if __name__ == "__main__":
    sys.exit(main())
