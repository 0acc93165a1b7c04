"""The demo's progress bar: task time over duration, 100 % only for a task that ended well."""

from __future__ import annotations

import io
import json

from rich.console import Console
from rich.progress import Progress, TaskID

from forceplan.service.demo import _show, _show_end


def _line(state: str, task_t: float) -> str:
    arm = {"t": 70.0, "state": state, "task_t": task_t, "force": 0.1}
    return json.dumps({"progress": {"rob1": arm}, "duration": 60.0})


def _bar() -> tuple[Progress, TaskID]:
    progress = Progress(console=Console(file=io.StringIO()))
    return progress, progress.add_task("task", total=1.0, status="")


def test_the_bar_ends_at_100_percent_with_the_final_state() -> None:
    progress, bar = _bar()
    last = _show(progress, bar, _line("track", 58.2))
    assert progress.tasks[0].completed == 58.2 / 60.0
    assert last is not None
    _show_end(progress, bar, last, 0)
    assert progress.tasks[0].completed == 1.0
    assert progress.tasks[0].fields["status"] == "rob1: done"


def test_a_fault_does_not_fill_the_bar() -> None:
    progress, bar = _bar()
    _show(progress, bar, _line("track", 12.0))
    last = _show(progress, bar, _line("retract", 0.0))  # the task clock was reset
    assert last is not None
    _show_end(progress, bar, last, 1)
    assert progress.tasks[0].completed == 12.0 / 60.0
    assert progress.tasks[0].fields["status"] == "rob1: fault"
