"""One error path for every `forceplan` subcommand: a user's mistake is one line on stderr.

An error the user can cause (a file, a flag, a port, a recording, an unreachable router) is
printed as ``<prog>: <cause> — <fix>`` with exit code 2; the traceback only with ``--debug``.
Anything else is a bug and keeps its traceback (exit 1). `UserError` is raised by our own
checks; `describe` also recognises the errors the libraries raise for the same causes.
"""

from __future__ import annotations

import argparse
import errno
import re
import sys
import traceback
from collections.abc import Callable
from typing import NoReturn

__all__ = ["USAGE_ERROR", "OneLineParser", "UserError", "clean_library_text", "describe", "guard"]

USAGE_ERROR = 2


class UserError(Exception):
    """A mistake the user can fix: `message` names the cause, `hint` the fix (optional)."""

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        return self.message if self.hint is None else f"{self.message} — {self.hint}"


# Rust source locations that zenoh appends to its messages ("... at /root/.cargo/.../x.rs:447.")
_RUST_LOCATION = re.compile(r"\s*\bat\s+\S+\.rs:\d+\.?")
_RUST_DEBUG_WRAPPER = re.compile(r"Single\(([^()]*)\)")


def clean_library_text(text: str) -> str:
    """A library's message without its internals: no Rust source paths, one line."""
    text = _RUST_LOCATION.sub("", text)
    text = _RUST_DEBUG_WRAPPER.sub(r"\1", text)
    return " ".join(text.split()).rstrip(" .!") or "unknown error"


def _in_use(exc: BaseException) -> bool:
    """EADDRINUSE here or in the chain (uvloop wraps it in an OSError without errno)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno == errno.EADDRINUSE:
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def _os_error(exc: OSError) -> str | None:
    if _in_use(exc):
        return str(
            UserError(
                f"address already in use: {clean_library_text(str(exc))}",
                "another daemon or sim is running there: stop it, or choose another port",
            )
        )
    if exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror.lower()}"
    return None


def describe(exc: BaseException) -> str | None:
    """The one-line message for an error the user caused, or None for a bug."""
    if isinstance(exc, UserError):
        return str(exc)
    # Both processes' config errors name the file and the field.
    from forceplan.adapters.cellfile import ConfigError

    if isinstance(exc, ConfigError):
        return " ".join(str(exc).split())
    from forceplan.service.runtime.links import UnknownLinkError

    if isinstance(exc, UnknownLinkError):
        return str(UserError(str(exc), "choose --transport egm or zenoh"))
    if isinstance(exc, OSError):
        return _os_error(exc)
    if type(exc).__name__ == "ZError":  # zenoh, without importing it here
        return str(
            UserError(
                f"zenoh: {clean_library_text(str(exc))}",
                "is a router running? (forceplan router), and the daemon started with "
                "forceplan run --zenoh-connect",
            )
        )
    return None


def guard(prog: str, action: Callable[[], int], *, debug: bool = False) -> int:
    """Run `action`; a user's error becomes one line on stderr and exit code 2."""
    try:
        return action()
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        message = describe(exc)
        if message is None:
            raise  # a bug: keep its traceback
        if debug:
            traceback.print_exc()
        print(f"{prog}: {message}", file=sys.stderr)
        return USAGE_ERROR


class OneLineParser(argparse.ArgumentParser):
    """argparse with the same one-line errors (no usage block), exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"{self.prog}: {message} (see {self.prog} --help)\n")
