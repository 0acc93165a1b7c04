"""The forceplan key space (documented in docs/zenoh.md). Pure functions, no zenoh import.

The command names come from `schemas.COMMAND_TABLE`, the one table of remote commands.

forceplan/<cell>/daemon                 liveliness token while the daemon runs
forceplan/<cell>/<arm>/alive            liveliness token per arm served by the daemon
forceplan/<cell>/<arm>/state            state stream (msgpack, STATE_VERSION)
forceplan/<cell>/object/state           a cooperative cell's held object (same schema)
forceplan/<cell>/cmd/<name>             command queryables (msgpack request/reply)
forceplan/<cell>/<arm>/robot/feedback   robot -> daemon feedback (zenoh robot link)
forceplan/<cell>/<arm>/robot/target     daemon -> robot targets (zenoh robot link)
"""

from __future__ import annotations

import re

from forceplan.adapters.zenoh.schemas import COMMAND_TABLE

ROOT = "forceplan"
COMMANDS: tuple[str, ...] = tuple(command.name for command in COMMAND_TABLE)

_CHUNK = re.compile(r"^[A-Za-z0-9_.-]+$")


class KeyNameError(ValueError):
    """A cell or arm name that cannot be one key-expression chunk."""


def _chunk(kind: str, value: str) -> str:
    if not _CHUNK.match(value):
        raise KeyNameError(f"{kind} {value!r} must match [A-Za-z0-9_.-]+ (no '/', '*', '$', '?')")
    return value


def _cell(cell: str) -> str:
    return f"{ROOT}/{_chunk('cell', cell)}"


def _arm(cell: str, arm: str) -> str:
    return f"{_cell(cell)}/{_chunk('arm', arm)}"


def daemon_token(cell: str) -> str:
    return f"{_cell(cell)}/daemon"


def arm_token(cell: str, arm: str) -> str:
    return f"{_arm(cell, arm)}/alive"


def state_key(cell: str, arm: str) -> str:
    return f"{_arm(cell, arm)}/state"


def all_states(cell: str) -> str:
    return f"{_cell(cell)}/*/state"


def command_key(cell: str, name: str) -> str:
    return f"{_cell(cell)}/cmd/{_chunk('command', name)}"


def command_space(cell: str) -> str:
    return f"{_cell(cell)}/cmd/*"


def command_name(key_expr: str) -> str | None:
    """The command a concrete query key names, or None when it is not `forceplan/<c>/cmd/<n>`."""
    parts = key_expr.split("/")
    if len(parts) != 4 or parts[0] != ROOT or parts[2] != "cmd":
        return None
    return parts[3]


def feedback_key(cell: str, arm: str) -> str:
    return f"{_arm(cell, arm)}/robot/feedback"


def target_key(cell: str, arm: str) -> str:
    return f"{_arm(cell, arm)}/robot/target"


def cell_space(cell: str) -> str:
    return f"{_cell(cell)}/**"
