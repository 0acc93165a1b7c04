"""Building zenoh session configs: a base file (credentials, TLS, ACL) plus explicit overrides.

Tests and tools pass explicit endpoints and keep multicast scouting off, so nothing leaves
127.0.0.1 unless a config says so.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import zenoh

Mode = Literal["client", "peer", "router"]


@dataclass(frozen=True)
class SessionSettings:
    """What a forceplan process needs to open its zenoh session.

    `config_path` is a zenoh json5 file (credentials, TLS, access control); the other fields
    override it. `user`/`password` set `transport/auth/usrpwd` for a client.
    """

    mode: Mode = "client"
    connect: Sequence[str] = ()
    listen: Sequence[str] = ()
    config_path: str | Path | None = None
    user: str | None = None
    password: str | None = None
    multicast_scouting: bool = False
    extra: dict[str, object] = field(default_factory=dict)


def build_config(settings: SessionSettings) -> zenoh.Config:
    """A `zenoh.Config` from a file (if any) with `settings` inserted over it."""
    if settings.config_path is not None:
        config = zenoh.Config.from_file(str(settings.config_path))
    else:
        config = zenoh.Config()
    config.insert_json5("mode", json.dumps(settings.mode))
    if settings.connect:
        config.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    if settings.listen:
        config.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    if settings.user is not None:
        usrpwd = {"user": settings.user, "password": settings.password or ""}
        config.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    for key, value in settings.extra.items():
        config.insert_json5(key, json.dumps(value))
    return config


def open_session(settings: SessionSettings) -> zenoh.Session:
    """Open a session (use it in a `with` block). Raises `zenoh.ZError` when it cannot connect."""
    return zenoh.open(build_config(settings))
