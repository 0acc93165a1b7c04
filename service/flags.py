"""Types for command-line flags, checked like the experiment file's own values; `add_options`,
which declares a command's arguments from a table of name -> help, and `add_command`.

Each type is an argparse ``type=``: it returns the parsed value or raises ``ArgumentTypeError``
with a message naming the problem (argparse prefixes the flag).
"""

from __future__ import annotations

import argparse
import inspect
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, TypeVar

#: The robot links built in (`service/runtime/links.py` registers them by these names).
TRANSPORTS = ("egm", "zenoh")

_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")


MAX_FEEDBACK_TIMEOUT_S = 10.0  # a lockstep sim's stalls; a real robot wants 0.5 s or less


def outer_rate(text: str) -> float:
    """An outer-loop rate in Hz, validated by the config's own rule (it divides 250 Hz)."""
    from pydantic import ValidationError

    from forceplan.service.config import ControllerConfig

    value = finite_float(text)
    try:
        ControllerConfig.model_validate({"outer_rate_hz": value})
    except ValidationError as exc:
        reason = exc.errors()[0]["msg"].removeprefix("Value error, ")
        raise argparse.ArgumentTypeError(reason) from None
    return value


def feedback_timeout(text: str) -> float:
    """The robot-feedback watchdog in s, validated by [safety]'s own rule."""
    value = finite_float(text)
    if not 0.0 < value <= MAX_FEEDBACK_TIMEOUT_S:
        raise argparse.ArgumentTypeError(
            f"must be in (0, {MAX_FEEDBACK_TIMEOUT_S:g}] s, got {value:g}"
        )
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def positive_int(text: str) -> int:
    value = _integer(text, "a whole number")
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def seed(text: str) -> int:
    value = _integer(text, "a whole number")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def udp_port(text: str) -> int:
    value = _integer(text, "a port number")
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1..65535, got {value}")
    return value


def _integer(text: str, expected: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None


def host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def zenoh_endpoint(text: str) -> str:
    if not _ENDPOINT.match(text):
        raise argparse.ArgumentTypeError(
            f"expected a zenoh endpoint like tcp/127.0.0.1:7447, got {text!r}"
        )
    return text


def existing_file(text: str) -> Path:
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: not a file")
    return path


def folder(text: str) -> Path:
    """An output folder: it may not exist yet, but must not be a file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: exists and is not a folder")
    return path


#: The value each named argument of the forceplan commands takes (its argparse settings): one
#: name is one kind of value in every command, so a command's table gives only name and help.
VALUES: Final[dict[str, dict[str, Any]]] = {
    "config": {"type": existing_file},
    "recording": {"type": existing_file},
    "--config": {"type": existing_file, "metavar": "FILE"},
    "--zenoh-config": {"type": existing_file, "metavar": "FILE"},
    "--stats": {"type": Path, "metavar": "FILE"},
    "--out": {"type": folder, "metavar": "DIR"},
    "--truth": {"type": folder, "metavar": "DIR"},
    "--rate": {"type": outer_rate, "metavar": "HZ"},
    "--port": {"type": udp_port, "metavar": "P"},
    "--feedback-timeout": {"type": feedback_timeout, "metavar": "S"},
    "--timeout": {"type": positive_float, "metavar": "S"},
    "--duration": {"type": positive_float, "metavar": "S"},
    "--seed": {"type": seed, "metavar": "N"},
    "--decimation": {"type": positive_int, "metavar": "N"},
    "--sensor": {"type": host_port, "metavar": "HOST:PORT"},
    "--zenoh-connect": {"type": zenoh_endpoint, "metavar": "ENDPOINT"},
    "--connect": {"type": zenoh_endpoint, "metavar": "ENDPOINT"},
    "--listen": {"type": zenoh_endpoint, "metavar": "ENDPOINT"},
}


@dataclass(frozen=True)
class Option:
    """An argument's help, and settings of its own (default, action, ...) beside its `VALUES`."""

    help: str
    settings: dict[str, Any] = field(default_factory=dict)


def option(help_text: str, **settings: Any) -> Option:
    return Option(help_text, settings)


def switch(help_text: str) -> Option:
    """An option that is off unless given."""
    return Option(help_text, {"action": "store_true"})


def add_options(parser: argparse.ArgumentParser, table: dict[str, str | Option]) -> None:
    """Declare the table's arguments in its order: name -> help, or -> `option(help, ...)`; a
    name not in `VALUES` takes a string unless its settings say otherwise."""
    for name, entry in table.items():
        given = entry if isinstance(entry, Option) else Option(entry)
        parser.add_argument(name, **VALUES.get(name, {}), **given.settings, help=given.help)


_Parser = TypeVar("_Parser", bound=argparse.ArgumentParser)


def add_command(
    subparsers: argparse._SubParsersAction[_Parser],
    name: str,
    handler: Callable[[argparse.Namespace], int],
    parents: Sequence[_Parser],
) -> _Parser:
    """A subcommand that runs `handler` (``args.handler``), described by the handler's docstring:
    its first line is the help in the command list, the paragraph after it the description."""
    summary, _, details = (inspect.getdoc(handler) or "").partition("\n\n")
    command = subparsers.add_parser(
        name, parents=list(parents), help=summary, description=" ".join(details.split())
    )
    command.set_defaults(handler=handler)
    return command
