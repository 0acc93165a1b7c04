"""`forceplan client ...` and `forceplan router`: subcommands registered by `service/cli.py`.

    forceplan client [--cell C] [--arm A] [--connect E] [--config F] [--timeout S] [--json]
                     status|start|stop|pause|resume|tare|set-force N|load-task FILE|
                     identify-load [--tilt RAD]|watch [--duration S] [--count-only]
    forceplan router [--listen tcp/127.0.0.1:7447] [--config deploy/zenoh-router.json5]

Also runnable alone: `python -m forceplan.service.remote.cli_zenoh client status`.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from forceplan.adapters.zenoh.schemas import COMMAND_TABLE, Command
from forceplan.service import flags
from forceplan.service.errors import OneLineParser, UserError, guard
from forceplan.service.remote.client_view import format_reply, format_status, no_reply_hint

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_subcommands(
    subparsers: argparse._SubParsersAction[OneLineParser],
    parents: Sequence[OneLineParser] = (),
) -> None:
    client = flags.add_command(subparsers, "client", _run_client, parents)
    flags.add_options(
        client,
        {
            "--cell": flags.option("the cell's name ([cell].name)", default="cell1"),
            "--arm": flags.option("the arm to watch ([cell.arms].name)", default="rob1"),
            "--connect": flags.option(
                f"the router's endpoint, repeatable (default {DEFAULT_ENDPOINT})", action="append"
            ),
            "--config": "zenoh json5 client config (credentials, TLS)",
            "--timeout": flags.option(
                "seconds to wait for a command's reply (default 2)", default=2.0
            ),
            "--json": flags.switch("print JSON (one object per line) for scripts"),
        },
    )
    _add_actions(client, list(parents))
    router = flags.add_command(subparsers, "router", _run_router, parents)
    flags.add_options(
        router,
        {
            "--listen": flags.option(
                f"endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT})", action="append"
            ),
            "--config": "zenoh json5 router config: credentials, TLS, access "
            "(deploy/zenoh-router.json5)",
            "--cfg": flags.option(
                "insert a value over the config, as zenohd --cfg (e.g. 'transport/link/tls:{...}')",
                action="append",
                default=[],
                metavar="KEY:JSON",
            ),
        },
    )


def _add_actions(client: OneLineParser, parents: list[OneLineParser]) -> None:
    actions = client.add_subparsers(dest="action", required=True, metavar="ACTION")
    for command in COMMAND_TABLE:  # one subcommand per remote command, a positional per field
        action = actions.add_parser(
            command.cli_name, parents=parents, help=command.help, description=command.help
        )
        action.set_defaults(command=command)
        for field, info in command.request.model_fields.items():
            if field == "toml":  # the CLI reads the file; the wire carries its text
                action.add_argument("file", type=flags.existing_file, help="experiment file (TOML)")
            elif info.is_required():
                action.add_argument(field, type=flags.finite_float, help=info.description)
            else:  # an optional field is an option, left out of the request when not given
                action.add_argument(f"--{field}", type=flags.finite_float, help=info.description)
    watch = actions.add_parser(
        "watch",
        parents=parents,
        help="follow the state: a live table on a terminal, one line per state change otherwise",
        description="A live table on a terminal; otherwise one line per state change and a "
        "summary at the end (JSON lines with --json).",
    )
    flags.add_options(
        watch,
        {
            "--duration": "stop after S seconds",
            "--count-only": flags.switch(
                "print only the JSON summary of what was received (counts, losses)"
            ),
        },
    )


def _run_router(args: argparse.Namespace) -> int:
    """run a zenoh router for daemons and clients, until SIGINT/SIGTERM

    A zenoh router (zenohd's role) that daemons and clients connect to.
    """
    from forceplan.service.remote.router import run_router

    listen = args.listen or ([] if args.config else [DEFAULT_ENDPOINT])
    overrides: dict[str, object] = {}
    for item in args.cfg:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise UserError(f"--cfg {item!r}: expected KEY:JSON")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise UserError(f"--cfg {item!r}: the value is not JSON ({exc})") from None
    return run_router(listen, args.config, overrides)


def _run_client(args: argparse.Namespace) -> int:
    """command or watch a daemon over zenoh (through a router)

    Talk to a daemon started with forceplan run --zenoh-connect, through a router (forceplan
    router).
    """
    import zenoh

    from forceplan.adapters.zenoh.config import SessionSettings, open_session
    from forceplan.service.errors import clean_library_text
    from forceplan.service.remote.client import ControlClient

    connect = args.connect or ([] if args.config else [DEFAULT_ENDPOINT])
    where = ", ".join(connect) or str(args.config)
    settings = SessionSettings(mode="client", connect=connect, config_path=args.config)
    try:
        session = open_session(settings)
    except zenoh.ZError as exc:
        raise UserError(
            f"cannot reach a zenoh router at {where}: {clean_library_text(str(exc))}",
            "start one with forceplan router, and the daemon with forceplan run CONFIG "
            f"--zenoh-connect {where}",
        ) from None
    with session:
        if args.action == "watch":
            from forceplan.service.remote.watch import watch

            return watch(session, args, where)
        return _command(ControlClient(session, args.cell), args, where)


def _command(client: Any, args: argparse.Namespace, where: str) -> int:
    command: Command = args.command
    fields = {
        field: args.file.read_text() if field == "toml" else getattr(args, field)
        for field in command.request.model_fields
    }
    fields = {field: value for field, value in fields.items() if value is not None}
    reply = client.call(command.name, fields, timeout=args.timeout)
    if args.json:
        print(json.dumps(reply, default=str))
    elif reply.get("code") == "no_reply":
        raise UserError(
            f"no reply from cell {args.cell!r} within {args.timeout:g} s",
            no_reply_hint(args.cell, where),
        )
    elif args.action == "status" and reply.get("ok"):
        print("\n".join(format_status(reply.get("status") or {})))
    else:
        print(format_reply(args.action, reply))
    return 0 if reply.get("ok") else 1


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="forceplan")
    parser.add_argument("--debug", action="store_true", help="tracebacks for errors")
    add_subcommands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return guard(f"forceplan {args.command}", lambda: int(args.handler(args)), debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
