"""The daemon's control surface fits what the zenoh glue expects (mypy, and by name at run
time)."""

from __future__ import annotations

import inspect

from forceplan.service.remote.control_api import ControlApi
from forceplan.service.remote.remote import RemoteControl
from forceplan.service.runtime.control import CellControl
from forceplan.service.runtime.daemon import Daemon


def _control_is_a_control_api(daemon: Daemon) -> ControlApi:
    return daemon.control  # mypy: CellControl satisfies the ControlApi protocol


def _on_step_is_a_step_listener(daemon: Daemon, remote: RemoteControl) -> None:
    daemon.listeners.append(remote.on_step)  # mypy: signature matches StateListener


def test_daemon_has_every_control_api_method() -> None:
    wanted = {n for n, _ in inspect.getmembers(ControlApi, inspect.isfunction) if n[0] != "_"}
    assert wanted <= {n for n, _ in inspect.getmembers(CellControl, inspect.isfunction)}
    assert {"status", "start_task", "set_force", "load_task"} <= wanted
