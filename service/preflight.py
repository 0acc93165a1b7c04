"""Checks an experiment file before any process or folder is started for it.

Both processes validate their own part when they start; these checks run first, in the
command the user typed, so that a broken file is one line there and nothing is left behind.
"""

from __future__ import annotations

from pathlib import Path

from forceplan.service.config import ExperimentConfig, load_experiment
from forceplan.service.errors import UserError
from forceplan.service.flags import TRANSPORTS


def check_daemon_part(path: Path, *, transport: str | None = None) -> ExperimentConfig:
    """The daemon's view of the file, with the things it would otherwise fail on later."""
    config = load_experiment(path)
    if not config.urdf_path.is_file():
        raise UserError(
            f"{config.source}: cell.urdf: no such file {config.urdf_path}",
            "the path is relative to the experiment file",
        )
    chosen = transport or config.controller.transport
    if chosen not in TRANSPORTS:
        raise UserError(
            f"{config.source}: controller.transport: unknown robot link {chosen!r}",
            f"choose one of {', '.join(TRANSPORTS)}",
        )
    return config


def check_sim_part(path: Path) -> None:
    """The sim's view of the same file ([cell] and [sim])."""
    from forceplan.sim_robot.config import load_config

    load_config(path)


def check_cell_file(path: Path, *, transport: str | None = None) -> ExperimentConfig:
    """Both parts, as the demo needs them before it starts the two processes."""
    config = check_daemon_part(path, transport=transport)
    check_sim_part(path)
    return config


def check_ports_free(config: ExperimentConfig, transport: str | None, port: int | None) -> None:
    """Each arm's EGM port can be bound (before the daemon starts and logs anything)."""
    import socket

    if (transport or config.controller.transport) != "egm":
        return
    host = config.controller.host
    for index, arm in enumerate(config.cell.arms):
        number = arm.egm_port if port is None else port + index
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind((host, number))
            except OSError as exc:
                where = "--port" if port is not None else f"[cell.arms] egm_port of {arm.name}"
                raise UserError(
                    f"cannot listen on udp {host}:{number} for {arm.name}: "
                    f"{(exc.strerror or str(exc)).lower()}",
                    f"another daemon may be running there: stop it, or change {where}",
                ) from None


def check_router(endpoints: tuple[str, ...], config_path: Path | None) -> None:
    """The zenoh router the daemon is told to use answers (a session opens and closes)."""
    if not endpoints and config_path is None:
        return
    import zenoh

    from forceplan.adapters.zenoh.config import SessionSettings, open_session
    from forceplan.service.errors import clean_library_text

    where = ", ".join(endpoints) or str(config_path)
    try:
        with open_session(SessionSettings(connect=endpoints, config_path=config_path)):
            pass
    except zenoh.ZError as exc:
        raise UserError(
            f"cannot reach a zenoh router at {where}: {clean_library_text(str(exc))}",
            f"start one first (forceplan router --listen {endpoints[0] if endpoints else '...'})",
        ) from None
