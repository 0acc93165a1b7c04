"""`forceplan client watch`: a live table on a terminal, one line per state change otherwise.

Off a terminal (a pipe, a log file) each state change of an arm and each appearance or loss of
the daemon is one line as it happens (JSON lines with `--json`), then a summary. `--count-only`
prints only the summary (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import zenoh

from forceplan.service.remote.client import StateWatcher, StreamStats
from forceplan.service.remote.client_view import state_line

POLL_S = 0.1
PRESENCE_GRACE_S = 1.0  # the router's answer about the daemon's token takes a moment


def watch(session: zenoh.Session, args: argparse.Namespace, where: str) -> int:
    deadline = None if args.duration is None else time.monotonic() + args.duration
    live = sys.stdout.isatty() and not args.json and not args.count_only
    with StateWatcher(session, args.cell, args.arm) as watcher:
        try:
            if args.count_only:
                _sleep_until(deadline)
            elif live:
                _live_view(watcher, args, deadline)
            else:
                _lines(watcher, args, deadline)
        except KeyboardInterrupt:
            pass
        summary = _summary(watcher)
    if live:
        print()  # the live table leaves the cursor on its last line
    if args.count_only or args.json:
        print(json.dumps(summary))
    else:
        print(_summary_text(summary, where))
    return 0


def _summary(watcher: StateWatcher) -> dict[str, Any]:
    streams = watcher.snapshot()
    return {
        "arms": {arm: stats.summary() for arm, stats in streams.items()},
        "received": sum(s.received for s in streams.values()),
        "daemon_alive": watcher.daemon_alive(),
        "presence_events": len(watcher.presence_events),
    }


def _summary_text(summary: dict[str, Any], where: str) -> str:
    if not summary["received"]:
        return (
            f"received nothing through {where}: is a daemon running with "
            f"forceplan run CONFIG --zenoh-connect {where}?"
        )
    arms = ", ".join(
        f"{arm} {s['received']} states ({s['missing']} lost)" for arm, s in summary["arms"].items()
    )
    alive = "up" if summary["daemon_alive"] else "down"
    return f"received {arms}; daemon {alive} at the end"


def _sleep_until(deadline: float | None) -> None:
    while deadline is None or time.monotonic() < deadline:
        left = POLL_S if deadline is None else deadline - time.monotonic()
        time.sleep(max(0.0, min(POLL_S, left)))


def _lines(watcher: StateWatcher, args: argparse.Namespace, deadline: float | None) -> None:
    alive: bool | None = None
    unsure_until = time.monotonic() + PRESENCE_GRACE_S
    while deadline is None or time.monotonic() < deadline:
        now_alive = watcher.daemon_alive()
        if now_alive != alive and (now_alive or time.monotonic() > unsure_until):
            alive = now_alive
            _emit(args, {"daemon_alive": alive}, f"daemon {'up' if alive else 'not seen'}")
        if alive is not None:  # a state can come before the token: the daemon's line first
            for arm, message in watcher.take_changes():
                _emit(args, {"arm": arm, **_plain(message)}, state_line(arm, message))
        time.sleep(POLL_S)


def _emit(args: argparse.Namespace, record: dict[str, Any], text: str) -> None:
    print(json.dumps(record, default=str) if args.json else text, flush=True)


def _plain(message: dict[str, Any]) -> dict[str, Any]:
    keep = ("t", "state", "force", "force_desired", "fault", "seq")
    return {key: message[key] for key in keep if key in message}


def _live_view(watcher: StateWatcher, args: argparse.Namespace, deadline: float | None) -> None:
    from rich.live import Live

    with Live(_render(watcher, args), refresh_per_second=10, transient=False) as live:
        while deadline is None or time.monotonic() < deadline:
            time.sleep(POLL_S)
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
    state = str(latest.get("state", "-"))
    return [state, fd_text, fz, e_mm, str(stats.received), str(stats.missing)]
