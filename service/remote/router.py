"""`forceplan router`: a zenoh router (the python library's router mode) until SIGINT/SIGTERM.

Prints `READY <endpoints>` on stdout once listening. Credentials, TLS and access control come
from `--config` (see deploy/zenoh-router.json5, which zenohd also reads).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import FrameType

from forceplan.adapters.zenoh.config import SessionSettings, open_session


def run_router(
    listen: Sequence[str],
    config_path: str | Path | None = None,
    overrides: Mapping[str, object] | None = None,
) -> int:
    """Serve until SIGINT/SIGTERM. `overrides` are inserted over the config (key path -> value),
    like zenohd's `--cfg key:value`."""
    stop = threading.Event()

    def _stop(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        settings = SessionSettings(
            mode="router", listen=listen, config_path=config_path, extra=dict(overrides or {})
        )
        with open_session(settings) as session:
            print(f"READY {' '.join(listen) or '(listen from config)'} zid={session.zid()}")
            sys.stdout.flush()
            while not stop.wait(0.5):
                pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
